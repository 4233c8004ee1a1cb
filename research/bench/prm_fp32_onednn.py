"""Tried and dropped: the cached fp32 scorer on oneDNN's fused linear ops, against the shipped eager scorer.

    python docs/results/bench/prm_fp32_onednn.py --threads 1 --json out.json

The variant (`score_suffix_onednn`, kept only here) is `score_suffix_fp32` with every GEMM replaced by
`mkldnn::_linear_pointwise` on weights prepacked once: the bias inside every GEMM, the exact GELU fused into the
fc layer, the residual add fused into both projections. Attention is the shipped code. It matches the shipped
scorer to 1e-6. Paper preset, K = 2048, score only; each repeat measures the fp32 matmul peak (2048^3) and then
every variant once, so drifting load hits all of them alike; best time per variant over the repeats.
"""
import argparse
import json
import math
import time

import numpy as np
import torch

from rover_drake.bench.prm import cached_flops_per_candidate, matmul_peak_gflops, random_observation
from rover_drake.verifiers.prm import modeling_prm
from rover_drake.verifiers.prm.cached_scoring import score_suffix_fp32
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
from rover_drake.precision import describe_cpu

_linear = torch.ops.mkldnn._linear_pointwise
_softmax_out = torch.ops.aten._softmax.out
_packed: dict = {}


def packed_weights(weights, rows: int):
    """The four GEMM weights of every layer reordered once into oneDNN's blocked layout."""
    key = (id(weights), rows)
    if key not in _packed:
        pack = lambda w: torch.ops.mkldnn._reorder_linear_weight(w, rows)
        _packed[key] = [(l1w, l1b, pack(wqkv), bqkv, pack(wo), bo, l2w, l2b, pack(wfc), bfc, pack(wpr), bpr)
                        for (l1w, l1b, wqkv, bqkv, wo, bo, l2w, l2b, wfc, bfc, wpr, bpr) in weights]
    return _packed[key]


def score_suffix_onednn(model, act, weights, keys, values, qkv0):
    n, hsz = act.shape
    nh = model.config.num_heads
    hd = hsz // nh
    eps = model.blocks[0].ln_1.eps
    last = len(weights) - 1
    p = keys.shape[2]
    sizes = {"scores": nh * n * 3 * (p + 3), "probs": nh * n * 3 * (p + 3), "prod": n * 3 * hsz,
             "heads": n * 3 * hsz}
    work = {name: act.new_empty(size) for name, size in sizes.items()}

    def buf(name, *shape):
        return work[name][:math.prod(shape)].view(*shape)

    def layer_norm(inp, w, b):
        return torch.native_layer_norm(inp, (hsz,), w, b, eps)[0]

    x = act.new_empty(n, 3, hsz)
    x[:, 0] = act
    x[:, 1:] = model._query_embeds(act.dtype)
    x = x.view(n * 3, hsz)
    for li, (l1w, l1b, wqkv, bqkv, wo, bo, l2w, l2b, wfc, bfc, wpr, bpr) in enumerate(packed_weights(weights, 3 * n)):
        lo = 1 if li == last else 0
        r = 3 - lo
        if li == 0:
            qkv = act.new_empty(n, 3, 3 * hsz)
            qkv[:, 1:] = qkv0
            qkv[:, 1:, :hsz] *= 1.0 / math.sqrt(hd)
            qkv[:, 0] = _linear(layer_norm(act, l1w, l1b), wqkv, bqkv, "none", [], "")
        else:
            qkv = _linear(layer_norm(x, l1w, l1b), wqkv, bqkv, "none", [], "").view(n, 3, 3 * hsz)
        qkv5 = qkv.view(n, 3, 3, nh, hd)
        q = qkv5[:, lo:, 0]
        k_s, v_s = qkv5[:, :, 1], qkv5[:, :, 2]
        s = buf("scores", nh, n, r, p + 3)
        torch.bmm(q.reshape(n * r, nh, hd).transpose(0, 1), keys[li].transpose(1, 2),
                  out=s.view(nh, n * r, p + 3)[..., :p])
        for j in range(3):
            i0 = max(0, j - lo)
            prod = torch.mul(q[:, i0:], k_s[:, j:j + 1], out=buf("prod", n, r - i0, nh, hd))
            col = s[..., p + j]
            col.permute(1, 2, 0)[:, i0:] = prod.sum(-1)
            if i0:
                col[:, :, :i0] = float("-inf")
        a = _softmax_out(s, -1, False, out=buf("probs", nh, n, r, p + 3))
        o = buf("heads", n, r, nh, hd)
        torch.bmm(a.view(nh, n * r, p + 3)[..., :p], values[li], out=o.view(n * r, nh, hd).transpose(0, 1))
        a_s = a[..., p:].permute(1, 2, 0, 3)
        for j in range(3):
            i0 = max(0, j - lo)
            o[:, i0:].addcmul_(a_s[:, i0:, :, j:j + 1], v_s[:, j:j + 1])
        if lo:
            x = x.view(n, 3, hsz)[:, lo:].reshape(n * r, hsz)
        x = _linear.binary(o.view(n * r, hsz), x, wo, bo, "add")
        hmid = _linear(layer_norm(x, l2w, l2b), wfc, bfc, "gelu", [], "none")
        x = _linear.binary(hmid, x, wpr, bpr, "add")
    return x.view(n, r, hsz)


ap = argparse.ArgumentParser()
ap.add_argument("--threads", type=int, default=1)
ap.add_argument("--repeats", type=int, default=4)
ap.add_argument("--chunks", type=int, nargs="+", default=[128, 256, 512])
ap.add_argument("--json", required=True)
args = ap.parse_args()
torch.set_num_threads(args.threads)
torch.manual_seed(0)
cfg = PrmConfig.preset("paper")
model = RoVerPrm(cfg, dtype="fp32").eval()
for mod in model.modules():  # non-zero biases, so that the fused bias paths are really compared
    if isinstance(mod, torch.nn.Linear) and mod.bias is not None:
        mod.bias.data.normal_(0, 0.02)
obs = random_observation(cfg)
k = 2048
acts = torch.from_numpy(np.random.default_rng(1).uniform(-1, 1, (k, 7)).astype(np.float32))
cache = model.pre_encode(obs, dtype=torch.float32)
variants = {"eager": score_suffix_fp32, "onednn": score_suffix_onednn}
ref = model.score(cache, acts[:600], dtype=torch.float32)
modeling_prm.score_suffix_fp32 = score_suffix_onednn
out = model.score(cache, acts[:600], chunk_size=256, dtype=torch.float32)
max_diff = max(float((out[0] - ref[0]).abs().max()), float((out[1] - ref[1]).abs().max()))
best = {(v, c): math.inf for v in variants for c in args.chunks}
peaks = []
for _ in range(args.repeats):
    peaks.append(matmul_peak_gflops())
    for (v, c) in best:
        modeling_prm.score_suffix_fp32 = variants[v]
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            model.score(cache, acts, chunk_size=c, dtype=torch.float32)
            times.append(time.perf_counter() - t0)
        best[(v, c)] = min(best[(v, c)], min(times))
peak = max(peaks)
flops = cached_flops_per_candidate(cfg) * k
rows = [{"variant": v, "chunk": c, "ms_per_candidate": 1e3 * s / k, "fp32_peak_fraction": flops / s / 1e9 / peak}
        for (v, c), s in best.items()]
for r in rows:
    print(f"{r['variant']:7s} chunk {r['chunk']:4d}: {r['ms_per_candidate']:.4f} ms per candidate, "
          f"{r['fp32_peak_fraction']:.3f} of the fp32 peak")
report = {"threads": args.threads, "candidates": k, "peaks_gflops": peaks, "peak_gflops": peak,
          "onednn_vs_eager_max_abs_diff": max_diff, "cpu": describe_cpu("fp32", torch.device("cpu")),
          "torch": torch.__version__, "rows": rows}
with open(args.json, "w") as fh:
    json.dump(report, fh, indent=1)
