"""Keypoint error of locator verifiers on rendered first frames (no policy runs).

    python research/prm_locator/first_frames.py render OUT.npz --task pick_place --condition unseen_object \
        --seeds 52000 52049
    python research/prm_locator/first_frames.py measure OUT.npz LOCATOR_FOLDER [LOCATOR_FOLDER ...] --json J

`render` stores each scene's overhead frame, state, words and the true x, y of the named object and its place;
`measure` prints each locator's median / mean / 90th-percentile error of both points in cm.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def render(out: Path, task: str, condition: str, first: int, last: int) -> None:
    from rover_drake.rollout.settings import LoopSettings, make_loop
    from rover_drake.verifiers.locator.modeling_locator import POINTS

    rows = {"overhead": [], "state": [], "instruction": [], "points": [], "seed": []}
    for seed in range(first, last + 1):
        loop, _ = make_loop(LoopSettings(task=task, condition=condition, policy="scripted", rover=False),
                            scene_seed=seed)
        obs = loop.diagram.GetOutputPort("observation").Eval(loop.create_context(seed))
        scene = loop.scene
        pts = [scene.object(scene.target.get(role, scene.target["object"])).position[:2] for role in POINTS]
        rows["overhead"].append(np.asarray(obs["overhead"]))
        rows["state"].append(np.asarray(obs["state"], np.float32))
        rows["instruction"].append(obs["instruction"])
        rows["points"].append(np.asarray(pts, np.float64))
        rows["seed"].append(seed)
        print(seed, obs["instruction"], flush=True)
    np.savez_compressed(out, task=task, condition=condition, **{k: np.asarray(v) for k, v in rows.items()})


def measure(frames: Path, folders: list[Path], task: str | None = None) -> dict:
    import torch

    from rover_drake.verifiers.locator.modeling_locator import LocatorVerifier

    torch.set_num_threads(1)
    f = np.load(frames)
    task = task or str(f["task"])
    out = {"frames": str(frames), "task": task, "condition": str(f["condition"]),
           "seeds": [int(f["seed"].min()), int(f["seed"].max())], "n": int(len(f["seed"]))}
    for folder in folders:
        v = LocatorVerifier.from_pretrained(folder)
        pts, _ = v.estimate(f["overhead"], [str(t) for t in f["instruction"]], f["state"],
                            np.full(len(f["seed"]), v.task_index(task)))
        err = np.linalg.norm(pts - f["points"], axis=-1) * 100.0  # [n, 2] cm
        row = {}
        for i, name in enumerate(("object", "place")):
            e = err[:, i]
            row[name] = {"median_cm": float(np.median(e)), "mean_cm": float(e.mean()),
                         "p90_cm": float(np.percentile(e, 90)), "within_2cm": float((e < 2).mean())}
        out[str(folder)] = row
        print(folder, json.dumps(row))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("render")
    r.add_argument("out", type=Path)
    r.add_argument("--task", default="pick_place")
    r.add_argument("--condition", default="unseen_object")
    r.add_argument("--seeds", type=int, nargs=2, required=True, metavar=("FIRST", "LAST"))
    m = sub.add_parser("measure")
    m.add_argument("frames", type=Path)
    m.add_argument("folders", type=Path, nargs="+")
    m.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    if args.cmd == "render":
        render(args.out, args.task, args.condition, *args.seeds)
    else:
        res = measure(args.frames, args.folders)
        if args.json:
            args.json.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
