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


def score_suffix_fp32(model, act: torch.Tensor, weights, keys: torch.Tensor, values: torch.Tensor,
                      qkv0: torch.Tensor) -> torch.Tensor:
    """fp32 twin of `score_suffix` laid out for the CPU: act [N, H] -> query hiddens [N, 2, H].

    `weights` from `suffix_weights(model, torch.float32, prescale_q=True)`. Everything stays in the QKV GEMM's
    natural [N, token, head, d] layout: the prefix scores are one strided bmm per layer (no copy of the queries),
    prefix and suffix scores share one buffer and one softmax, and the head merge is fused into the
    multiply-adds of the 3 suffix values. Matches the full forward to < 1e-5 (tests/prm/test_prm_model.py).
    """
    cfg = model.config
    n, hsz = act.shape
    nh = cfg.num_heads
    hd = hsz // nh
    eps = model.blocks[0].ln_1.eps
    last = len(weights) - 1
    p = keys.shape[2]
    qkv0 = qkv0.clone()
    qkv0[:, :hsz] *= 1.0 / math.sqrt(hd)  # the weights' query rows are prescaled; so must layer 0's queries be
    x = None  # [N, r, H] residual stream
    for li, (l1w, l1b, wqkv, bqkv, wo, bo, l2w, l2b, wfc, bfc, wpr, bpr) in enumerate(weights):
        if li == 0:
            qkv = act.new_empty(n, 3, 3 * hsz)
            torch.addmm(bqkv, F.layer_norm(act, (hsz,), l1w, l1b, eps), wqkv.t(), out=qkv[:, 0])
            qkv[:, 1:] = qkv0
            x = torch.cat([act.unsqueeze(1), model._query_embeds(act.dtype).unsqueeze(0).expand(n, 2, hsz)], 1)
        else:
            qkv = F.linear(F.layer_norm(x, (hsz,), l1w, l1b, eps), wqkv, bqkv)
        qkv = qkv.view(n, 3, 3, nh, hd)
        lo = 1 if li == last else 0  # last layer: the action's output is unused
        r = 3 - lo
        q = qkv[:, lo:, 0]  # [N, r, nh, hd], scaled
        k_s, v_s = qkv[:, :, 1], qkv[:, :, 2]  # [N, 3, nh, hd]
        s = act.new_empty(nh, n, r, p + 3)  # scores: prefix keys, then the 3 suffix keys
        s[..., :p] = torch.bmm(q.reshape(n * r, nh, hd).transpose(0, 1), keys[li].transpose(1, 2)).view(nh, n, r, p)
        s_s = (q.unsqueeze(2) * k_s.unsqueeze(1)).sum(-1)  # [N, r, 3, nh]: elementwise beats N x heads tiny GEMMs
        torch.add(s_s.permute(3, 0, 1, 2), causal_bias(r, s.dtype, s.device), out=s[..., p:])
        a = torch.softmax(s, -1)
        o_p = torch.bmm(a.view(nh, n * r, p + 3)[..., :p], values[li]).view(nh, n, r, hd).permute(1, 2, 0, 3)
        a_s = a[..., p:].permute(1, 2, 0, 3)  # [N, r, nh, 3]
        o = act.new_empty(n, r, nh, hd)  # heads merged: [N, r, H] once viewed
        torch.addcmul(o_p, a_s[..., 0:1], v_s[:, 0:1], out=o)
        o.addcmul_(a_s[..., 1:2], v_s[:, 1:2]).addcmul_(a_s[..., 2:3], v_s[:, 2:3])
        x = torch.addmm(bo, o.view(n * r, hsz), wo.t()).view(n, r, hsz).add_(x[:, lo:])
        hmid = F.gelu(F.linear(F.layer_norm(x, (hsz,), l2w, l2b, eps), wfc, bfc))
        x = torch.addmm(bpr, hmid.view(n * r, -1), wpr.t()).view(n, r, hsz).add_(x)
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
