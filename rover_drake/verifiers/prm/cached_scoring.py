"""The cached scorer's inner loop: the three suffix tokens of K candidates through every layer against the
prefix keys and values of `pre_encode`, in fp32 (`score_suffix_fp32`) or bf16 (`score_suffix`), and the
low-precision copies it runs on.

`RoVerPrm.pre_encode` and `RoVerPrm.score` call these; the `model` argument is the model.
"""

from __future__ import annotations

import copy
import math

import torch
import torch.nn.functional as F


def lowp_twin(model, dtype: torch.dtype):
    """A copy of the model in `dtype` for the fast pre_encode (made once per weights version): casting the
    fp32 encoders on every tick would cost as much as running them."""
    version = model._weights_version()
    hit = model._twin_cache.get(dtype)
    if hit is not None and hit[0] == version:
        return hit[1]
    saved = (model._lowp_weights, model._text_cache, model._twin_cache)
    model._lowp_weights, model._text_cache, model._twin_cache = {}, {}, {}
    try:
        with torch.inference_mode(False), torch.no_grad():  # normal tensors, so versions are tracked
            twin = copy.deepcopy(model).to(dtype).eval().requires_grad_(False)
    finally:
        model._lowp_weights, model._text_cache, model._twin_cache = saved
    model._twin_cache = {dtype: (version, twin)}
    return twin

def suffix_weights(model, dtype: torch.dtype, prescale_q: bool = False) -> list[tuple[torch.Tensor, ...]]:
    """Per-layer weights for the cached scorer, in `dtype` (low-precision copies refreshed after updates).

    `prescale_q`: the query rows of the QKV weight and bias multiplied by 1/sqrt(head_dim) (the fp32 path's
    attention then needs no scaling pass)."""
    version = model._weights_version()
    key = (dtype, model.device, prescale_q)
    hit = model._lowp_weights.get(key)
    if hit is not None and hit[0] == version:
        return hit[1]
    layers = []
    for blk in model.blocks:
        # Matmul weights in `dtype`; LayerNorm parameters stay fp32 (the residual stream is fp32).
        mats = [t.detach().to(dtype) for t in (blk.c_attn.weight, blk.c_attn.bias, blk.c_proj.weight,
                                               blk.c_proj.bias, blk.c_fc.weight, blk.c_fc.bias,
                                               blk.mlp_proj.weight, blk.mlp_proj.bias)]
        norms = [t.detach() for t in (blk.ln_1.weight, blk.ln_1.bias, blk.ln_2.weight, blk.ln_2.bias)]
        if prescale_q:
            hsz = blk.c_proj.weight.shape[0]
            scale = 1.0 / math.sqrt(hsz // model.config.num_heads)
            mats[0], mats[1] = mats[0].clone(), mats[1].clone()
            mats[0][:hsz] *= scale
            mats[1][:hsz] *= scale
        layers.append((norms[0], norms[1], mats[0], mats[1], mats[2], mats[3], norms[2], norms[3], *mats[4:]))
    kept = {k: v for k, v in model._lowp_weights.items() if v[0] == version and k != key}
    model._lowp_weights = {**kept, key: (version, layers)}
    return layers


_softmax_out = torch.ops.aten._softmax.out


def score_suffix_fp32(model, act: torch.Tensor, weights, keys: torch.Tensor, values: torch.Tensor,
                      qkv0: torch.Tensor) -> torch.Tensor:
    """fp32 twin of `score_suffix` laid out for the CPU: act [N, H] -> query hiddens [N, 2, H].

    `weights` from `suffix_weights(model, torch.float32, prescale_q=True)`. Everything stays in the QKV GEMM's
    natural [N, token, head, d] layout: the prefix scores are one strided bmm per layer (no copy of the queries),
    prefix and suffix scores share one buffer and one softmax, and the head merge is fused into the
    multiply-adds of the suffix values. Matches the full forward to < 1e-5 (tests/prm/test_prm_model.py).

    Every intermediate but LayerNorm's output lives in one workspace that all layers reuse: a fresh multi-MB
    tensor per op pays its first-touch page faults on every layer (`native_layer_norm.out` computes into a
    temporary and copies, so the functional op, allocation included, is faster). Both bmms write straight into
    their strided destinations, the residual adds are in-place `addmm_`, and biases are added after the GEMM:
    MKL's addmm with a broadcast bias, and a bias carried in the GEMM as an extra input column of ones, both
    measured slower here (README, Benchmarks).
    Only the causal suffix pairs are computed: query token t sees suffix key j only for j <= t.
    """
    cfg = model.config
    n, hsz = act.shape
    nh = cfg.num_heads
    hd = hsz // nh
    eps = model.blocks[0].ln_1.eps
    last = len(weights) - 1
    p = keys.shape[2]
    ffn = weights[0][8].shape[0]
    sizes = {"scores": nh * n * 3 * (p + 3), "probs": nh * n * 3 * (p + 3), "prod": n * 3 * hsz,
             "heads": n * 3 * hsz, "mlp": n * 3 * ffn}
    work = {name: act.new_empty(size) for name, size in sizes.items()}

    def buf(name: str, *shape: int) -> torch.Tensor:  # a contiguous view at the front of one workspace buffer
        return work[name][:math.prod(shape)].view(*shape)

    def layer_norm(inp: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return torch.native_layer_norm(inp, (hsz,), w, b, eps)[0]

    x = act.new_empty(n, 3, hsz)  # the residual stream: the action token, then the two query tokens
    x[:, 0] = act
    x[:, 1:] = model._query_embeds(act.dtype)
    qkv = act.new_empty(n, 3, 3 * hsz)
    qkv[:, 1:] = qkv0  # layer 0's query-token QKV does not depend on the candidate
    qkv[:, 1:, :hsz] *= 1.0 / math.sqrt(hd)  # the weights' query rows are prescaled; so must layer 0's queries be
    for li, (l1w, l1b, wqkv, bqkv, wo, bo, l2w, l2b, wfc, bfc, wpr, bpr) in enumerate(weights):
        lo = 1 if li == last else 0  # last layer: the action's output is unused
        r = 3 - lo
        if li == 0:
            qkv[:, 0] = torch.addmm(bqkv, layer_norm(act, l1w, l1b), wqkv.t())
        else:
            torch.mm(layer_norm(x, l1w, l1b).view(n * 3, hsz), wqkv.t(), out=qkv.view(n * 3, 3 * hsz)).add_(bqkv)
        qkv5 = qkv.view(n, 3, 3, nh, hd)
        q = qkv5[:, lo:, 0]  # [N, r, nh, hd], scaled
        k_s, v_s = qkv5[:, :, 1], qkv5[:, :, 2]  # [N, 3, nh, hd]
        s = buf("scores", nh, n, r, p + 3)  # prefix keys, then the 3 suffix keys
        torch.bmm(q.reshape(n * r, nh, hd).transpose(0, 1), keys[li].transpose(1, 2),
                  out=s.view(nh, n * r, p + 3)[..., :p])  # straight into the strided score buffer: no copy
        for j in range(3):  # elementwise beats N x heads tiny GEMMs
            i0 = max(0, j - lo)  # first query row that may see suffix key j
            prod = torch.mul(q[:, i0:], k_s[:, j:j + 1], out=buf("prod", n, r - i0, nh, hd))
            col = s[..., p + j]  # [nh, N, r]
            col.permute(1, 2, 0)[:, i0:] = prod.sum(-1)
            if i0:
                col[:, :, :i0] = float("-inf")
        a = _softmax_out(s, -1, False, out=buf("probs", nh, n, r, p + 3))
        o = buf("heads", n, r, nh, hd)  # heads merged: [N, r, H] once viewed; the bmm writes them in place
        torch.bmm(a.view(nh, n * r, p + 3)[..., :p], values[li], out=o.view(n * r, nh, hd).transpose(0, 1))
        a_s = a[..., p:].permute(1, 2, 0, 3)  # [N, r, nh, 3]
        for j in range(3):
            i0 = max(0, j - lo)  # masked pairs have probability exactly 0: skipping them changes nothing
            o[:, i0:].addcmul_(a_s[:, i0:, :, j:j + 1], v_s[:, j:j + 1])
        if lo:
            x = x[:, lo:].contiguous()
        xf = x.view(n * r, hsz)
        xf.addmm_(o.view(n * r, hsz), wo.t()).add_(bo)
        hmid = torch.mm(layer_norm(x, l2w, l2b).view(n * r, hsz), wfc.t(), out=buf("mlp", n * r, ffn)).add_(bfc)
        torch.ops.aten.gelu_(hmid)
        xf.addmm_(hmid, wpr.t()).add_(bpr)
    return x


def score_suffix(model, act: torch.Tensor, weights, keys: torch.Tensor, values: torch.Tensor,
                 qkv0: torch.Tensor) -> torch.Tensor:
    """The suffix through all layers against the cached prefix K/V. act [N, H] -> query hiddens [N, 2, H].

    The prefix part of attention is one GEMM per layer against the cached keys [heads, P, d] and the 3x3
    causal model part is separate; the two softmax parts are merged with a shared max. Exact dead work is
    skipped: layer 0's query-token QKV comes from the cache, and the last layer only needs the action's K/V.
    """
    cfg = model.config
    n, hsz = act.shape
    nh = cfg.num_heads
    hd = hsz // nh
    scale = 1.0 / math.sqrt(hd)
    eps = model.blocks[0].ln_1.eps
    last = len(weights) - 1

    def lin(inp: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return F.linear(inp.to(w.dtype), w, b).float()  # fp32 residual stream, matmul in w's dtype

    def lin_lowp(inp: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return F.linear(inp.to(w.dtype), w, b)

    x = None  # [N, 3, H] residual stream, once the queries depend on the candidate
    for li, (l1w, l1b, wqkv, bqkv, wo, bo, l2w, l2b, wfc, bfc, wpr, bpr) in enumerate(weights):
        if li == 0:
            qkv_a = lin_lowp(F.layer_norm(act, (hsz,), l1w, l1b, eps), wqkv, bqkv)
            qkv = torch.cat([qkv_a.unsqueeze(1), qkv0.unsqueeze(0).expand(n, 2, 3 * hsz)], dim=1)
            x = torch.cat([act.unsqueeze(1), model._query_embeds(act.dtype).unsqueeze(0).expand(n, 2, hsz)], 1)
        else:
            qkv = lin_lowp(F.layer_norm(x, (hsz,), l1w, l1b, eps), wqkv, bqkv)
        # [N, 3, 3, nh, hd] -> [3 (q,k,v), nh, N, 3 tokens, hd]
        qkv = qkv.view(n, 3, 3, nh, hd).permute(2, 3, 0, 1, 4)
        rows = slice(1, 3) if li == last else slice(0, 3)  # last layer: the action's output is unused
        q = qkv[0][:, :, rows].contiguous()
        k_s, v_s = qkv[1], qkv[2]
        r = q.shape[2]
        s_p = torch.bmm(q.view(nh, n * r, hd), keys[li].transpose(1, 2)).mul_(scale)  # [nh, N*r, P]
        s_s = (q.unsqueeze(3) * k_s.unsqueeze(2)).sum(-1).mul_(scale)  # [nh, N, r, 3]: no tiny GEMMs
        s_s = s_s + causal_bias(r, s_s.dtype, s_s.device)
        # the two softmax parts share one max; the cached K/V are never copied per candidate
        m = torch.maximum(s_p.amax(-1).view(nh, n, r), s_s.amax(-1))
        e_p = s_p.view(nh, n, r, -1).sub_(m.unsqueeze(-1)).exp_()
        e_s = (s_s - m.unsqueeze(-1)).exp_()
        denom = e_p.sum(-1) + e_s.sum(-1)
        o = torch.bmm(e_p.view(nh, n * r, -1), values[li]).view(nh, n, r, hd)
        for j in range(3):  # 3 suffix keys: multiply-adds beat N x heads tiny GEMMs
            o.add_(e_s[..., j:j + 1] * v_s[:, :, j:j + 1])
        o.div_(denom.unsqueeze(-1))
        o = o.permute(1, 2, 0, 3).reshape(n, r, hsz)
        x = x[:, rows] + lin(o, wo, bo)
        # bf16 path: the 4H-wide GELU activations stay in bf16 between the two MLP matmuls
        hmid = F.gelu(F.linear(F.layer_norm(x, (hsz,), l2w, l2b, eps).to(wfc.dtype), wfc, bfc))
        x = x + F.linear(hmid, wpr, bpr).float()
    return x


_BIAS_CACHE: dict = {}


def causal_bias(rows: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Additive mask for the suffix's model part: the last `rows` suffix tokens over all 3."""
    key = (rows, dtype, str(device))
    if key not in _BIAS_CACHE:
        full = torch.full((3, 3), float("-inf")).triu(1)[3 - rows:]
        _BIAS_CACHE[key] = full.to(dtype=dtype, device=device)
    return _BIAS_CACHE[key]
