"""Before/after of the cached fp32 scorer in one process: paper preset, K=1000, score only, interleaved repeats.

    python docs/results/bench/prm_fp32_before_after.py --old 7f11c42 --threads 2 --json out.json

The old `score_suffix_fp32` is read from git at `--old`; the new one is the working tree's. Each repeat measures the
fp32 matmul peak (2048^3) and then every variant once, so drifting load hits all of them alike.
"""
import argparse
import importlib.util
import json
import subprocess
import tempfile
import time

import numpy as np
import torch
import torch.nn.functional as F

from rover_drake.bench.prm import cached_flops_per_candidate, matmul_peak_gflops, random_observation
from rover_drake.verifiers.prm.cached_scoring import score_suffix_fp32, suffix_weights
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
from rover_drake.precision import describe_cpu

ap = argparse.ArgumentParser()
ap.add_argument("--old", required=True, help="git revision holding the old rover_drake/verifiers/prm/cached_scoring.py")
ap.add_argument("--threads", type=int, default=1)
ap.add_argument("--repeats", type=int, default=5)
ap.add_argument("--chunks", type=int, nargs="+", default=[256, 512])
ap.add_argument("--json", required=True)
args = ap.parse_args()
torch.set_num_threads(args.threads)
src = subprocess.run(["git", "show", f"{args.old}:rover_drake/verifiers/prm/cached_scoring.py"], check=True,
                     capture_output=True, text=True).stdout
with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as fh:
    fh.write(src)
spec = importlib.util.spec_from_file_location("old_cached_scoring", fh.name)
old = importlib.util.module_from_spec(spec)
spec.loader.exec_module(old)

torch.manual_seed(0)
cfg = PrmConfig.preset("paper")
m = RoVerPrm(cfg, device="cpu", dtype="fp32").eval()
acts = torch.from_numpy(np.random.default_rng(1).uniform(-1, 1, (1000, 7)).astype(np.float32))
cache = m.pre_encode(random_observation(cfg), dtype="fp32")
K, V, Q0 = cache.as_dtype(torch.float32)
w = suffix_weights(m, torch.float32, prescale_q=True)


@torch.inference_mode()
def run(fn, chunk):
    out = []
    for s in range(0, acts.shape[0], chunk):
        tok = m.embed_ln(m.amplifier(m.action_embed(acts[s:s + chunk])) + m.wpe.weight[cfg.prefix_len])
        hid = fn(m, tok, w, K, V, Q0)
        hid = F.layer_norm(hid, (hid.shape[-1],), m.ln_f.weight, m.ln_f.bias, m.ln_f.eps)
        out.append(m._heads(hid[:, 0], hid[:, 1])[0])
    return torch.cat(out)


variants = {f"{label} (chunk {c})": (fn, c) for c in args.chunks
            for label, fn in (("before", old.score_suffix_fp32), ("after", score_suffix_fp32))}
with torch.inference_mode():  # the query hiddens, not the rewards: a random-init reward head is near constant
    tok = m.embed_ln(m.amplifier(m.action_embed(acts[:256])) + m.wpe.weight[cfg.prefix_len])
    ref = old.score_suffix_fp32(m, tok, w, K, V, Q0)
    diffs = {name: float((fn(m, tok, w, K, V, Q0) - ref).abs().max()) for name, (fn, c) in variants.items()}
times = {k: [] for k in variants}
peaks = []
for _ in range(args.repeats):
    peaks.append(matmul_peak_gflops(repeats=3))
    for name, (fn, c) in variants.items():
        t = time.perf_counter()
        run(fn, c)
        times[name].append(time.perf_counter() - t)
peaks.append(matmul_peak_gflops(repeats=3))
peak = max(peaks)
f = cached_flops_per_candidate(cfg)
res = {"old_revision": args.old, "threads": args.threads, "cpu": describe_cpu("fp32", m.device),
       "peak_gflops_best": peak, "peak_gflops_median": float(np.median(peaks)),
       "floor_ms_per_candidate": 1e3 * f / peak / 1e9, "load_avg": open("/proc/loadavg").read().split()[:3],
       "variants": {}}
for name, ts in times.items():
    med, best = float(np.median(ts)), float(min(ts))
    res["variants"][name] = {"median_ms_per_cand": med, "best_ms_per_cand": best, "max_abs_hidden_diff": diffs[name],
                             "fraction_median": f * 1000 / med / 1e9 / peak,
                             "fraction_best": f * 1000 / best / 1e9 / peak, "times_s": ts}
    print(f"{name}: median {med:.3f} ms/cand (best {best:.3f}), fraction of the fp32 peak "
          f"{f * 1000 / med / 1e9 / peak:.2f} (best {f * 1000 / best / 1e9 / peak:.2f}); |dh| {diffs[name]:.1e}")
print(f"peak best {peak:.0f} median {np.median(peaks):.0f} GFLOP/s; floor {res['floor_ms_per_candidate']:.3f} ms/cand")
with open(args.json, "w") as fh:
    json.dump(res, fh, indent=1)
