"""Why the shipped Diffusion Policy fails pick_place: each episode classified from the blocks' tracks.

    python docs/results/dp_failures/failures.py --seeds 50100 50159 --out docs/results/dp_failures/pp_seen_val.jsonl
    python docs/results/dp_failures/failures.py --summarize docs/results/dp_failures/pp_seen_val.jsonl

Validation seeds only (rover_drake/tasks/README.md). One line per episode, appended as each finishes (a rerun
skips the seeds already written). The base policy alone (its first proposal), the shipped DP (or `--policy-checkpoint`), Ta from its card.

Classes of a failed episode, checked in this order:
  fell           a block left the table (the task's failure check)
  wrong_block    the distractor was lifted more than 2 cm
  never_lifted   the named block never rose 2 cm
  wrong_square   the named block ended inside the other square
  in_square      it ended inside the named square, yet the episode did not succeed (not released or not settled)
  missed_square  lifted, then ended outside both squares
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from pathlib import Path

import numpy as np

LIFT = 0.02  # m above the block's starting height
SQUARE_HALF = 0.045  # the squares are 9 cm


def inside(p, square) -> bool:
    return abs(p[0] - square.position[0]) <= SQUARE_HALF and abs(p[1] - square.position[1]) <= SQUARE_HALF


def classify(scene, track: dict, success: bool, failed: bool) -> str:
    if success:
        return "success"
    if failed:
        return "fell"
    target = scene.target["object"]
    other = next(o.name for o in scene.objects if o.kind == "block" and o.name != target)
    rise = {name: float(np.max(track[name][:, 2]) - track[name][0, 2]) for name in (target, other)}
    if rise[other] > LIFT:
        return "wrong_block"
    if rise[target] <= LIFT:
        return "never_lifted"
    end = track[target][-1]
    place = scene.object(scene.target["place"])
    wrong = next(o for o in scene.objects if o.kind == "target" and o.name != place.name)
    if inside(end, wrong):
        return "wrong_square"
    if inside(end, place):
        return "in_square"
    return "missed_square"


def one(job) -> dict:
    seed, checkpoint = job
    import torch

    torch.set_num_threads(1)
    from rover_drake.rollout.episode import run_episode
    from rover_drake.rollout.settings import LoopSettings, make_loop

    loop, notes = make_loop(LoopSettings(task="pick_place", condition="seen", policy="dp", rover=False,
                                         policy_checkpoint=checkpoint), scene_seed=seed)
    blocks = [o.name for o in loop.scene.objects if o.kind == "block"]
    track = {b: [] for b in blocks}

    def on_tick(k, lp, context):
        states = lp.task.object_states(lp.plant, lp.plant.GetMyContextFromRoot(context), lp.scene)
        for b in blocks:
            track[b].append(states[b]["position"])

    r = run_episode(loop, seed=seed, on_tick=on_tick)
    track = {b: np.asarray(v) for b, v in track.items()}
    label = classify(loop.scene, track, r.success, r.failed)
    target = loop.scene.target["object"]
    return {"seed": seed, "success": bool(r.success), "class": label, "steps": r.steps,
            "instruction": loop.scene.instruction, "policy": notes["policy"],
            "lift_target_m": float(track[target][:, 2].max() - track[target][0, 2]),
            "end_target_xy": [float(x) for x in track[target][-1, :2]]}


CLASSES = ("success", "wrong_block", "never_lifted", "wrong_square", "in_square", "missed_square", "fell")


def summarize(path: Path) -> None:
    """Class counts to stdout and a bar chart beside the file (`<name>.png`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    counts = {c: sum(r["class"] == c for r in rows) for c in CLASSES}
    print(json.dumps({"episodes": len(rows), **counts}))
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.bar(range(len(CLASSES)), [counts[c] for c in CLASSES], color=["tab:green"] + ["tab:red"] * 6)
    ax.set_xticks(range(len(CLASSES)), CLASSES, rotation=20)
    ax.set_ylabel("episodes")
    shipped = all(r["policy"].rstrip(" )").split(" (")[0].endswith("models/checkpoints/dp") for r in rows)
    ax.set_title(f"{'shipped DP' if shipped else 'DP ' + Path(rows[0]['policy'].split(' (')[0]).name} alone, "
                 f"pick_place/seen, {len(rows)} validation seeds")
    fig.tight_layout()
    fig.savefig(path.with_suffix(".png"), dpi=100)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs=2, help="first and last seed, inclusive")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--policy-checkpoint", default=None, help="a DP checkpoint folder (default: the shipped one)")
    ap.add_argument("--summarize", type=Path, help="count the classes of a finished file and plot them")
    a = ap.parse_args()
    if a.summarize:
        summarize(a.summarize)
        return
    if a.seeds is None or a.out is None:
        ap.error("--seeds FIRST LAST and --out FILE are needed unless --summarize is given")
    done = set()
    if a.out.exists():
        done = {json.loads(line)["seed"] for line in a.out.read_text().splitlines() if line.strip()}
    todo = [s for s in range(a.seeds[0], a.seeds[1] + 1) if s not in done]
    a.out.parent.mkdir(parents=True, exist_ok=True)
    with mp.get_context("spawn").Pool(a.workers) as pool, a.out.open("a") as f:
        for row in pool.imap_unordered(one, [(seed, a.policy_checkpoint) for seed in todo]):
            f.write(json.dumps(row) + "\n")
            f.flush()
            print(row["seed"], row["class"], row["steps"], flush=True)


if __name__ == "__main__":
    main()
