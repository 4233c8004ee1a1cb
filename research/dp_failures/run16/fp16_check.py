"""How far does storing the weights in fp16 move the Diffusion Policy's actions? Both copies see the same
observations and the same noise; the gap is set against the spread of the proposals themselves.

    python docs/results/dp_failures/run16/fp16_check.py --fp32 runs/dp16a/final --fp16 models/checkpoints/dp \
        --out docs/results/dp_failures/run16/fp16_check.json

Observations: pick_place/seen validation seeds 50 100-50 109 (rover_drake/tasks/README.md), ticks 0, 8 and 16 of
an episode that the fp32 copy drives (its first proposal, Ta actions a call). Actions in normalized units.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

TICKS = (0, 8, 16)
N = 8


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fp32", type=Path, required=True, help="the training run's fp32 checkpoint folder")
    ap.add_argument("--fp16", type=Path, required=True, help="its fp16 copy")
    ap.add_argument("--seeds", type=int, nargs=2, default=(50100, 50109), help="first and last, inclusive")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    torch.set_num_threads(1)
    from rover_drake.gym import make_env
    from rover_drake.policies.diffusion import DiffusionPolicy

    full, half = DiffusionPolicy.from_pretrained(a.fp32, "cpu"), DiffusionPolicy.from_pretrained(a.fp16, "cpu")
    env = make_env("pick_place", "seen", seed_range="val")
    gaps, spreads = [], []
    for seed in range(a.seeds[0], a.seeds[1] + 1):
        obs, info = env.reset(seed=seed)
        history = [obs, obs]  # To = 2: the first observation repeated, as the PolicySystem does
        chunk: list[np.ndarray] = []
        for tick in range(max(TICKS) + 1):
            o = {k: np.stack([h[k] for h in history]) for k in ("overhead", "wrist", "state")}
            o["instruction"] = info["instruction"]
            if tick in TICKS:
                p32 = full.predict_action(o, N, np.random.default_rng([seed, tick]))
                p16 = half.predict_action(o, N, np.random.default_rng([seed, tick]))
                gaps.append(float(np.abs(p16 - p32).max()))
                first = p32[:, 0, :6]
                spreads.append(float(np.linalg.norm(first - first.mean(0), axis=1).mean()))
            if not chunk:
                chunk = list(full.predict_action(o, 1, np.random.default_rng([seed, tick, 1]))[0])
            obs, _, terminated, truncated, info = env.step(chunk.pop(0).astype(np.float32))
            history = [history[-1], obs]
            if terminated or truncated:
                break
    env.close()
    row = {"fp32": str(a.fp32), "fp16": str(a.fp16), "observations": len(gaps), "proposals": N,
           "max_abs_gap_median": float(np.median(gaps)), "max_abs_gap_max": float(np.max(gaps)),
           "proposal_spread_mean": float(np.mean(spreads)),
           "note": "per observation: the largest |fp16 - fp32| over the 8 proposals' whole chunks, same noise; "
                   "spread: mean 6-D distance of the proposals' first actions to their mean"}
    a.out.write_text(json.dumps(row, indent=1) + "\n")
    print(json.dumps(row, indent=1))


if __name__ == "__main__":
    main()
