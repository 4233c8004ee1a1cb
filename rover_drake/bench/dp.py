"""`rover-drake bench dp`: one Diffusion Policy call (the encoding and 10 DDIM steps), the U-Net in its time-major
inference form (`policies/diffusion/time_major.py`, the default) against PyTorch's own layers (`time_major=False`),
interleaved in one run.

Setting: the shipped checkpoint (or `--policy-checkpoint`), a two-frame observation of random 128x128 images (the
cost does not depend on the pixels), N = 8 and N = 1 proposals, `--repeats` calls of each form in alternation, one
torch thread unless `--threads`. Reports the median ms per call for both forms, their ratio, and the largest
difference between the actions the two forms return for the same noise.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


def bench_dp(policy_checkpoint: str | None = None, repeats: int = 20, threads: int | None = None,
             sizes: tuple[int, ...] = (8, 1)) -> dict[str, Any]:
    """Times `DiffusionPolicy.predict_action` in both forms (see the module doc)."""
    import torch

    from rover_drake.policies.diffusion import DiffusionPolicy
    from rover_drake.precision import describe_cpu
    from rover_drake.rollout.settings import dp_checkpoint
    from rover_drake.threads import default_threads

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    folder = Path(policy_checkpoint) if policy_checkpoint else dp_checkpoint()
    if folder is None:
        raise FileNotFoundError("no Diffusion Policy checkpoint: pass --policy-checkpoint (a folder with "
                                "config.json and model.safetensors)")
    torch.set_num_threads(int(threads) if threads is not None else default_threads())
    policy = DiffusionPolicy.from_pretrained(folder, device="cpu")
    cfg = policy.config
    rng = np.random.default_rng(0)
    to = cfg.n_obs_steps
    obs = {cam: rng.integers(0, 256, (to, 128, 128, 3), dtype=np.uint8) for cam in ("overhead", "wrist")}
    obs.update(state=np.tile(np.array([0.45, -0.25, 0.3, np.pi, 0.0, 0.0, 1.0, 0.0], np.float32), (to, 1)),
               instruction="pick up the red block and place it on the blue plate")

    forms = {"time_major": policy.with_time_major(True), "standard": policy.with_time_major(False)}

    def call(n: int, form: str) -> np.ndarray:
        return forms[form].predict_action(obs, n, np.random.default_rng(1))  # the same noise for both forms

    rows = {}
    for n in sizes:
        ms = {"time_major": [], "standard": []}
        diff = float(np.abs(call(n, "time_major") - call(n, "standard")).max())  # also the warm-up of both forms
        for _ in range(repeats):
            for form in ms:
                t0 = time.perf_counter()
                call(n, form)
                ms[form].append(1e3 * (time.perf_counter() - t0))
        med = {form: float(np.median(v)) for form, v in ms.items()}
        rows[f"N={n}"] = {"call_ms_median": med, "standard_over_time_major": med["standard"] / med["time_major"],
                          "max_abs_action_difference": diff}
    return {"calls": rows, "forms_time_major": {form: forms[form].time_major for form in forms},
            "setting": {"policy_checkpoint": str(folder), "repeats": repeats, "torch_threads": torch.get_num_threads(),
                        "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
                        "horizon": cfg.horizon, "num_inference_steps": cfg.num_inference_steps,
                        "down_dims": list(cfg.down_dims), **describe_cpu("fp32")}}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", type=Path, default=None, help="write the report here (also printed)")
    parser.add_argument("--policy-checkpoint", default=None, help="a Diffusion Policy folder (default: the shipped one)")
    parser.add_argument("--repeats", type=int, default=20, help="calls of each form per N, alternating")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch CPU threads (default: the cores actually free)")


def run(args: argparse.Namespace) -> int:
    report = bench_dp(policy_checkpoint=args.policy_checkpoint, repeats=args.repeats, threads=args.threads)
    text = json.dumps(report, indent=2)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    for key, row in report["calls"].items():
        med = row["call_ms_median"]
        print(f"{key}: time-major {med['time_major']:.0f} ms, PyTorch layers {med['standard']:.0f} ms "
              f"({row['standard_over_time_major']:.2f}x); actions differ by at most "
              f"{row['max_abs_action_difference']:.1e}", file=sys.stderr)
    return 0
