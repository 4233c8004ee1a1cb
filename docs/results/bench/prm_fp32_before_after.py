"""Before/after of the cached fp32 scorer, same process, 1 thread, paper preset, K=1000 (score only)."""
import json, sys, time, importlib.util, numpy as np, torch, torch.nn.functional as F
torch.set_num_threads(1)
spec = importlib.util.spec_from_file_location("old_cs", "/tmp/perf/old_cached_scoring.py"); old = importlib.util.module_from_spec(spec); spec.loader.exec_module(old)
from rover_drake.prm.configuration_prm import PrmConfig
from rover_drake.prm.modeling_prm import RoVerPrm
from rover_drake.prm.cached_scoring import suffix_weights, score_suffix_fp32
from rover_drake.bench.prm import random_observation, cached_flops_per_candidate, matmul_peak_gflops
torch.manual_seed(0)
cfg = PrmConfig.preset("paper")
m = RoVerPrm(cfg, device="cpu", dtype="fp32").eval()
obs = random_observation(cfg)
acts = torch.from_numpy(np.random.default_rng(1).uniform(-1, 1, (1000, 7)).astype(np.float32))
cache = m.pre_encode(obs)
K, V, Q0 = cache.keys, cache.values, cache.query_qkv0
@torch.inference_mode()
def run(fn, w, chunk):
    out = []
    for s in range(0, acts.shape[0], chunk):
        tok = m.embed_ln(m.amplifier(m.action_embed(acts[s:s + chunk])) + m.wpe.weight[cfg.prefix_len])
        hid = fn(m, tok, w, K, V, Q0)
        hid = F.layer_norm(hid, (hid.shape[-1],), m.ln_f.weight, m.ln_f.bias, m.ln_f.eps)
        out.append(m._heads(hid[:, 0], hid[:, 1])[0])
    return torch.cat(out)
w_old = [tuple(t for t in l) for l in suffix_weights(m, torch.float32, prescale_q=False)]
w_new = suffix_weights(m, torch.float32, prescale_q=True)
variants = {"before (chunk 512)": (old.score_suffix, w_old, 512), "after (chunk 512)": (score_suffix_fp32, w_new, 512),
            "after (chunk 256)": (score_suffix_fp32, w_new, 256), "after (chunk 128)": (score_suffix_fp32, w_new, 128)}
ref = m.score(cache, acts, dtype="fp32")[0]
r_full = None
for name, (fn, w, c) in variants.items():
    print(name, "max |r - score()|", float((run(fn, w, c) - ref).abs().max()))
times = {k: [] for k in variants}
peaks = []
for rep in range(int(sys.argv[1]) if len(sys.argv) > 1 else 5):
    peaks.append(matmul_peak_gflops(repeats=3))
    for name, (fn, w, c) in variants.items():
        t = time.perf_counter(); run(fn, w, c); times[name].append(time.perf_counter() - t)
peaks.append(matmul_peak_gflops(repeats=3))
peak = max(peaks)
f = cached_flops_per_candidate(cfg)
res = {"threads": 1, "peak_gflops_best": peak, "peak_gflops_median": float(np.median(peaks)), "floor_ms_per_candidate": 1e3 * f / peak / 1e9, "variants": {}}
for name, ts in times.items():
    med, best = float(np.median(ts)), float(min(ts))
    res["variants"][name] = {"median_ms_per_cand": med, "best_ms_per_cand": best, "fraction_median": f * 1000 / med / 1e9 / peak,
                             "fraction_best": f * 1000 / best / 1e9 / peak, "times_s": ts}
    print(f"{name}: median {med:.3f} ms/cand (best {best:.3f}), fraction of fp32 peak {f*1000/med/1e9/peak:.2f} (best {f*1000/best/1e9/peak:.2f})")
print(f"peak best {peak:.0f} median {np.median(peaks):.0f} GFLOP/s; floor {res['floor_ms_per_candidate']:.3f} ms/cand; load {open('/proc/loadavg').read().split()[:3]}")
json.dump(res, open("/tmp/perf/beforeafter.json", "w"), indent=1)
