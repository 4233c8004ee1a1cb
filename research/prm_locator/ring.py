"""Directions around the expert at first frames: do a verifier's x, y directions point back at the expert's action?

    python research/prm_locator/ring.py --verifier models/checkpoints/prm_locator --verifier models/checkpoints/prm_small \
        --condition unseen_position --seeds 50060 50069 --out ring.json

For each task and validation scene, the first frame's observation (scripted base, privileged, so that the expert's
action is known) and eight candidates: the expert's action with its x, y moved by `radius` in eight directions.
Per verifier, task and radius: the median cosine between its x, y direction at a candidate and the way back to the
expert, and in how many scenes the expert's own action scores above the ring's median reward.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

RING = 8


def ring(expert: np.ndarray, radius: float) -> np.ndarray:
    angles = 2 * np.pi * np.arange(RING) / RING
    out = np.repeat(np.clip(expert, -1, 1)[None], RING, axis=0)
    out[:, 0] += radius * np.cos(angles)
    out[:, 1] += radius * np.sin(angles)
    return out


def main() -> None:
    import torch

    from rover_drake.rollout.settings import LoopSettings, make_loop
    from rover_drake.tasks import get_task
    from rover_drake.verifiers import load_verifier
    from rover_drake.verifiers.reference import expert_action

    ap = argparse.ArgumentParser()
    ap.add_argument("--verifier", action="append", required=True)
    ap.add_argument("--tasks", nargs="+", default=["pick_place", "stack_bowls", "push_button"])
    ap.add_argument("--condition", default="unseen_position")
    ap.add_argument("--seeds", nargs=2, type=int, default=[50060, 50069], help="first and last scene seed")
    ap.add_argument("--radius", nargs="+", type=float, default=[0.3, 0.1])
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    torch.set_num_threads(1)
    seeds = range(args.seeds[0], args.seeds[1] + 1)
    results: dict = {}
    for task in args.tasks:
        obs_list = []
        for seed in seeds:
            loop, _ = make_loop(LoopSettings(task=task, condition=args.condition, policy="scripted", rover=False,
                                             privileged=True), scene_seed=seed)
            obs = loop.diagram.GetOutputPort("observation").Eval(loop.create_context(seed))
            obs_list.append((obs, expert_action(get_task(task), obs)))
        for spec in args.verifier:
            v, _ = load_verifier(spec, task=task)
            for radius in args.radius:
                cosines, preferred = [], 0
                for obs, expert in obs_list:
                    cands = ring(expert, radius)
                    cache = v.pre_encode(obs)
                    if callable(getattr(v, "condition", None)):
                        cache = v.condition(cache, cands)
                    rewards, dirs = (np.asarray(x, dtype=np.float64) for x in v.score(cache, cands))
                    back = np.clip(expert, -1, 1)[None, :2] - cands[:, :2]
                    cos = (dirs[:, :2] * back).sum(1) / np.maximum(
                        np.linalg.norm(dirs[:, :2], axis=1) * np.linalg.norm(back, axis=1), 1e-12)
                    cosines.extend(cos.tolist())
                    near, _ = v.score(cache, np.clip(expert, -1, 1)[None])
                    preferred += int(float(np.asarray(near)[0]) > float(np.median(rewards)))
                row = {"median_cos_xy": float(np.median(cosines)), "expert_above_median": preferred,
                       "scenes": len(obs_list)}
                results.setdefault(spec, {}).setdefault(task, {})[str(radius)] = row
                print(f"{spec} {task} r={radius}: cos {row['median_cos_xy']:.3f}, expert preferred "
                      f"{preferred}/{len(obs_list)}", flush=True)
    out = {"settings": {k: v for k, v in vars(args).items() if k != "out"}, "results": results}
    args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
