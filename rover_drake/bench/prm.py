"""`rover-drake bench prm`: PRM scoring speed with and without the perception cache, in one run.

    rover-drake bench prm --preset paper --candidates 10 100 1000 10000 --json out/bench_prm.json

Three ways to score K candidates for one control tick (the paper's Table "Inference efficiency"):
  no_cache       perception re-encoded for every candidate (the paper's baseline; the full forward per candidate)
  feature_cache  encoders once, the transformer re-run over the whole sequence per candidate
  cache          `pre_encode` once (encoders + every layer's prefix keys/values), then `score` runs only the
                 action and query tokens of all K candidates
Times are per control tick and include the one `pre_encode` / encoding. `no_cache` costs the same per candidate
whatever K, so it is measured at small K and extrapolated linearly beyond (flagged in the JSON); likewise
`feature_cache` beyond `--feature-cache-max`. A large fp32 matmul measured in the same run gives the machine's peak.

dtype (`--dtype`, default auto): bf16 only where it is native (CPU flags avx512_bf16 or amx_bf16, or CUDA), fp32
elsewhere (rover_drake/precision.py): on an AVX2-only CPU bf16 matmuls are emulated and hundreds of times
slower. The JSON records the CPU capability, the native-bf16 flags found, the dtype chosen. When the chosen dtype is
bf16, fp32 is measured beside it.

threads (`--threads`, default `rover_drake.threads.default_threads()`): the cores actually free (affinity minus the
1-minute load average), at least 1; OpenMP threads on a core another process is using slow the run many times
over. Worker processes (eval) use 1 thread each.

`fp32_peak_fraction`: the cached fp32 scorer's matmul FLOP/s at the largest K (pre_encode excluded) over the fp32
matmul peak, the two measured in turns with samples of equal length and the median of their ratios taken
(`paired_peak_fraction`; `--paired-rounds`). `fp32_peak_fraction_vs_burst_peak` keeps the older form: the best
scorer run over the best of ten 2048^3 GEMMs, which on a host whose speed swings reads low.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from rover_drake.bench.baselines import score_feature_cache, score_no_cache
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
from rover_drake.precision import DTYPE_CHOICES, describe_cpu, dtype_name, resolve_dtype
from rover_drake.threads import available_cores, default_threads


def cached_flops_per_candidate(cfg: PrmConfig) -> float:
    """Matmul FLOPs the cached scorer performs per candidate (what `achieved_gflops` divides by)."""
    h, layers, t = cfg.hidden_size, cfg.num_layers, cfg.prefix_len + 3
    f = cfg.ffn_mult
    mac = cfg.action_dim * h + 4 * h * h  # action embedding + amplifier H->2H->H
    for li in range(layers):
        qkv_tokens = 1 if li == 0 else 3  # layer 0's query-token QKV comes from the cache
        rows = 2 if li == layers - 1 else 3  # the last layer needs only the action's K/V
        mac += qkv_tokens * 3 * h * h + rows * (h * h + 2 * f * h * h) + rows * 2 * h * t
    mac += h * h // 2 + (h // 2) * (h // 4) + h // 4 + h * h // 2 + (h // 2) * cfg.dir_dim  # heads
    return 2.0 * mac


def matmul_peak_gflops(n: int = 2048, dtype: torch.dtype = torch.float32, repeats: int = 5) -> float:
    a, b = torch.randn(n, n).to(dtype), torch.randn(n, n).to(dtype)
    a @ b  # warm-up
    best = min(_timed(lambda: a @ b) for _ in range(repeats))
    return 2.0 * n ** 3 / best / 1e9


def paired_peak_fraction(work: Callable[[], Any], flops: float, rounds: int = 7, n: int = 2048) -> dict[str, Any]:
    """FLOP/s of `work` (which does `flops` of matmul work) over the fp32 matmul peak, the two measured in turns.

    Each round times one peak sample, back-to-back n^3 GEMMs lasting about as long as one `work` call, then one
    `work` call; the fraction is the median over rounds of the two rates' ratio. On a shared host whose speed
    swings from second to second (here 53-92 GFLOP/s for one 2048^3 GEMM within 12 s), a peak taken as the best
    of a few 0.2 s GEMMs against a seconds-long scorer run compares a quiet moment with an average one; pairing
    equal-length samples cancels the host's drift. `work` runs once first as a warm-up."""
    if rounds < 1 or flops <= 0:
        raise ValueError(f"rounds must be >= 1 and flops > 0, got rounds={rounds}, flops={flops}")
    a, b = torch.randn(n, n), torch.randn(n, n)
    out = torch.empty(n, n)
    gemm = 2.0 * n ** 3
    work()
    reps = max(1, round(flops / gemm))  # the peak sample does as much work as one `work` call
    torch.mm(a, b, out=out)
    peaks, rates = [], []
    for _ in range(rounds):
        t = _timed(lambda: [torch.mm(a, b, out=out) for _ in range(reps)])
        peaks.append(reps * gemm / t / 1e9)
        rates.append(flops / _timed(work) / 1e9)
    ratios = np.asarray(rates) / np.asarray(peaks)
    return {"fraction": float(np.median(ratios)), "fraction_range": [float(ratios.min()), float(ratios.max())],
            "work_gflops": rates, "peak_gflops": peaks, "rounds": rounds, "gemm_n": n, "gemms_per_peak_sample": reps}


def _timed(fn: Callable[[], Any]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _best_time(fn: Callable[[], Any], repeats: int, budget_s: float = 20.0) -> float:
    """Best of up to `repeats` runs (fewer when one run is long), after one warm-up run."""
    first = _timed(fn)
    times = [first]
    while len(times) < repeats and sum(times) < budget_s:
        times.append(_timed(fn))
    return min(times[1:]) if len(times) > 1 else first


def random_observation(cfg: PrmConfig, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    s = cfg.image_size
    return {"overhead": rng.integers(0, 256, (s, s, 3), dtype=np.uint8),
            "wrist": rng.integers(0, 256, (s, s, 3), dtype=np.uint8),
            "state": np.concatenate([rng.uniform(-1, 1, 6), [1.0, 0.0]]).astype(np.float32),
            "instruction": "pick up the red block and put it in the bowl"}


def benchmark_prm(preset: str = "paper", candidates: tuple[int, ...] = (10, 100, 1000, 10000),
                  threads: int | None = None, dtype: str = "auto", no_cache_max: int = 10,
                  feature_cache_max: int = 1000, repeats: int = 3, chunk_size: int = 512, device: str | None = None,
                  seed: int = 0, progress: bool = True, paired_rounds: int = 7) -> dict[str, Any]:
    """Measure the three scoring paths; returns the JSON-ready report (see module docstring).
    `threads` None: `default_threads()`, the cores actually free."""
    if threads is None:
        threads = default_threads()
    if not candidates or any(int(k) < 1 for k in candidates):
        raise ValueError(f"candidates must be positive integers, got {candidates}")
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    cfg = PrmConfig.preset(preset)
    model = RoVerPrm(cfg, device=device, dtype="fp32").eval()  # every call below names its dtype
    fast = resolve_dtype(dtype, model.device)
    cpu = describe_cpu(dtype, model.device)
    obs = random_observation(cfg, seed)
    rng = np.random.default_rng(seed + 1)
    kmax = max(candidates)
    all_actions = torch.from_numpy(rng.uniform(-1, 1, (kmax, 7)).astype(np.float32))
    say = print if progress else (lambda *a, **k: None)
    load_before = os.getloadavg()[0]
    peak = matmul_peak_gflops()
    peak_bf16 = matmul_peak_gflops(dtype=torch.bfloat16) if fast == torch.bfloat16 else None
    say(f"bench prm: preset {preset}, {threads} threads, dtype {dtype} -> {dtype_name(fast)} "
        f"(capability {cpu['cpu_capability']}, native bf16 flags {cpu['native_bf16_flags']}), "
        f"fp32 matmul peak {peak:.0f} GFLOP/s")

    def cached(k: int, dt: torch.dtype) -> Callable[[], Any]:
        return lambda: model.score(model.pre_encode(obs, dtype=dt), all_actions[:k], chunk_size=chunk_size, dtype=dt)

    enc_s = _best_time(lambda: model.pre_encode(obs), repeats)
    enc_fast_s = _best_time(lambda: model.pre_encode(obs, dtype=fast), repeats)
    per_cand_no_cache = None
    per_cand_feature = None
    rows = []
    for k in sorted(int(c) for c in candidates):
        acts = all_actions[:k]
        row: dict[str, Any] = {"candidates": k}
        if k <= no_cache_max:
            row["no_cache_s"] = _best_time(lambda: score_no_cache(model, obs, acts), repeats)
            per_cand_no_cache = row["no_cache_s"] / k
            row["no_cache_extrapolated"] = False
        else:
            if per_cand_no_cache is None:
                per_cand_no_cache = _best_time(lambda: score_no_cache(model, obs, all_actions[:1]), repeats)
            row["no_cache_s"] = per_cand_no_cache * k
            row["no_cache_extrapolated"] = True
        if k <= feature_cache_max:
            row["feature_cache_s"] = _best_time(lambda: score_feature_cache(model, model.pre_encode(obs), acts),
                                                repeats)
            per_cand_feature = (row["feature_cache_s"] - enc_s) / k
            row["feature_cache_extrapolated"] = False
        else:
            if per_cand_feature is None:
                per_cand_feature = (_best_time(lambda: score_feature_cache(model, model.pre_encode(obs),
                                                                                 all_actions[:100]), repeats)
                                    - enc_s) / 100
            row["feature_cache_s"] = enc_s + per_cand_feature * k
            row["feature_cache_extrapolated"] = True
        row["cache_s"] = _best_time(cached(k, fast), repeats)
        row["speedup"] = row["no_cache_s"] / row["cache_s"]
        row["speedup_vs_feature_cache"] = row["feature_cache_s"] / row["cache_s"]
        row["per_action_ms"] = 1e3 * row["cache_s"] / k
        if fast != torch.float32:
            row["cache_fp32_s"] = _best_time(cached(k, torch.float32), repeats)
            row["speedup_fp32"] = row["no_cache_s"] / row["cache_fp32_s"]
            row["per_action_fp32_ms"] = 1e3 * row["cache_fp32_s"] / k
        rows.append(row)
        say("  " + ", ".join(f"{key}={val:.4g}" if isinstance(val, float) else f"{key}={val}"
                             for key, val in row.items()))
    # useful FLOP/s of the cached scoring alone (pre_encode excluded) at the largest K
    cache = model.pre_encode(obs, dtype=fast)
    score_s = _best_time(lambda: model.score(cache, all_actions, chunk_size=chunk_size, dtype=fast), repeats)
    achieved = cached_flops_per_candidate(cfg) * kmax / score_s / 1e9
    cache32 = model.pre_encode(obs, dtype=torch.float32)

    def score32() -> Any:  # the cached fp32 scorer at the largest K, pre_encode excluded
        return model.score(cache32, all_actions, chunk_size=chunk_size, dtype=torch.float32)

    score32_s = score_s if fast == torch.float32 else _best_time(score32, repeats)
    achieved32 = cached_flops_per_candidate(cfg) * kmax / score32_s / 1e9
    peak = max(peak, matmul_peak_gflops())  # again at the end: the best of both, so the fraction is not flattered
    paired = paired_peak_fraction(score32, cached_flops_per_candidate(cfg) * kmax, rounds=paired_rounds)
    say(f"  cached fp32 scorer at K={kmax}: {paired['fraction']:.2f} of the fp32 matmul peak (median of "
        f"{paired_rounds} paired rounds, range {paired['fraction_range'][0]:.2f}-{paired['fraction_range'][1]:.2f})")
    # agreement of the fast path with fp32 (scores of random-init weights; ranking is what selection uses)
    r32, _ = model.score(model.pre_encode(obs), all_actions[:1000], dtype=torch.float32)
    rf, _ = model.score(cache, all_actions[:1000], dtype=fast)
    report = {
        "preset": preset, "threads": threads, "torch_threads": torch.get_num_threads(),
        "cores_available": available_cores(), "device": str(model.device), "dtype": dtype,
        "dtype_chosen": dtype_name(fast), "cpu": cpu,
        "matmul_peak_gflops": peak, "matmul_peak_bf16_gflops": peak_bf16, "achieved_gflops": achieved,
        "achieved_fraction_of_peak": achieved / (peak_bf16 if peak_bf16 else peak),
        "fp32_score_only_s_at_max_k": score32_s, "fp32_achieved_gflops": achieved32,
        "fp32_ms_per_candidate_score_only": 1e3 * score32_s / kmax,
        "fp32_floor_ms_per_candidate": 1e3 * cached_flops_per_candidate(cfg) / (peak * 1e9),
        "fp32_peak_fraction": paired["fraction"], "fp32_peak_fraction_range": paired["fraction_range"],
        "fp32_peak_fraction_paired": paired,
        "fp32_peak_fraction_vs_burst_peak": achieved32 / peak,
        "cached_mflop_per_candidate": cached_flops_per_candidate(cfg) / 1e6,
        "pre_encode_fp32_s": enc_s, "pre_encode_s": enc_fast_s, "score_only_s_at_max_k": score_s, "chunk_size": chunk_size,
        "parameters_total": model.num_parameters(), "parameters_trainable": model.num_parameters(True),
        "no_cache_measured_up_to": no_cache_max, "feature_cache_measured_up_to": feature_cache_max,
        "fast_vs_fp32_reward_corr": float(torch.corrcoef(torch.stack([r32, rf]))[0, 1]),
        "fast_vs_fp32_top1_agree": bool(int(r32.argmax()) == int(rf.argmax())),
        "load_avg_1min": [load_before, os.getloadavg()[0]],
        "note": "random-init weights (cost is faithful; no pretrained weights are downloaded); times per control "
                "tick include the one pre_encode; *_extrapolated rows are per-candidate cost x K",
        "rows": rows,
    }
    return report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", default="paper", help="PrmConfig preset (paper, small, tiny)")
    parser.add_argument("--candidates", type=int, nargs="+", default=[10, 100, 1000, 10000])
    parser.add_argument("--json", type=Path, help="write the report here")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch CPU threads (default: the cores actually free, affinity minus the 1-min load)")
    parser.add_argument("--dtype", choices=DTYPE_CHOICES, default="auto",
                        help="scoring dtype of the cached path: auto = bf16 only where native (avx512_bf16/amx_bf16 "
                             "or CUDA), else fp32; fp32 is reported beside bf16")
    parser.add_argument("--no-cache-max", type=int, default=10,
                        help="measure no_cache up to this K, extrapolate linearly beyond")
    parser.add_argument("--feature-cache-max", type=int, default=1000,
                        help="measure feature_cache up to this K, extrapolate linearly beyond")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--chunk-size", type=int, default=512, help="candidates per batched scoring call")
    parser.add_argument("--device", default=None)
    parser.add_argument("--paired-rounds", type=int, default=7,
                        help="rounds of (peak sample, scorer run) behind fp32_peak_fraction")


def run(args: argparse.Namespace) -> int:
    report = benchmark_prm(args.preset, tuple(args.candidates), args.threads, args.dtype, args.no_cache_max,
                           args.feature_cache_max, args.repeats, args.chunk_size, args.device,
                           paired_rounds=args.paired_rounds)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=1) + "\n")
        print(f"bench prm: wrote {args.json}")
    return 0
