"""Render the first observation of many pick_place/seen scenes, with the named and the other block's positions
and the instruction rewritten to name the other block (the counterfactual), for grounding experiments.

    python docs/results/dp_failures/first_frames.py --seeds 0 799 --out FRAMES/train.npz
    python docs/results/dp_failures/first_frames.py --seeds 50200 50399 --out FRAMES/val.npz

Writes one .npz per 50 seeds beside `--out` as it goes (a rerun skips finished parts), then the joined file.
"""
import argparse
import multiprocessing as mp
from pathlib import Path

import numpy as np

PART = 50


def render(seeds):
    import torch

    torch.set_num_threads(1)
    from rover_drake.rollout.settings import LoopSettings, make_loop
    from rover_drake.tasks import catalog

    settings = LoopSettings(task="pick_place", condition="seen", policy="scripted", rover=False, cameras=True)
    rows = {k: [] for k in ("seed", "overhead", "wrist", "state", "named_xy", "other_xy")}
    text, counter = [], []
    for seed in seeds:
        loop, _ = make_loop(settings, scene_seed=seed)
        obs = loop.diagram.GetOutputPort("observation").Eval(loop.create_context(seed))
        scene = loop.scene
        named = scene.object(scene.target["object"])
        other = next(o for o in scene.objects if o.kind == "block" and o.name != named.name)
        words = lambda o: f"{o.color} {catalog.SHAPE_WORDS[o.shape]}"
        if words(named) not in scene.instruction:
            raise RuntimeError(f"seed {seed}: {words(named)!r} not in {scene.instruction!r}")
        rows["seed"].append(seed)
        rows["overhead"].append(np.asarray(obs["overhead"]))
        rows["wrist"].append(np.asarray(obs["wrist"]))
        rows["state"].append(np.asarray(obs["state"], np.float32))
        rows["named_xy"].append(np.asarray(named.position[:2], np.float32))
        rows["other_xy"].append(np.asarray(other.position[:2], np.float32))
        text.append(scene.instruction)
        counter.append(scene.instruction.replace(words(named), words(other)))
    return {**{k: np.stack(v) for k, v in rows.items()}, "instruction": np.array(text),
            "counterfactual": np.array(counter)}


def part(args):
    path, seeds = args
    if not path.exists():
        np.savez_compressed(path, **render(seeds))
    return path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs=2, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    seeds = list(range(a.seeds[0], a.seeds[1] + 1))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    jobs = [(a.out.with_name(f"{a.out.stem}_part{i // PART:03d}.npz"), seeds[i:i + PART])
            for i in range(0, len(seeds), PART)]
    with mp.get_context("spawn").Pool(a.workers) as pool:
        paths = []
        for p in pool.imap(part, jobs):
            paths.append(p)
            print(p, flush=True)
    parts = [dict(np.load(p)) for p in paths]
    np.savez_compressed(a.out, **{k: np.concatenate([q[k] for q in parts]) for k in parts[0]})


if __name__ == "__main__":
    main()
