"""`rover-drake soak`: RoVer episodes back to back in one process, and how much resident memory grows.

    rover-drake soak --episodes 100 --json soak.json

Every episode builds a fresh loop (as an evaluation worker does), runs it and drops it. Resident memory (VmRSS) is
read after each episode; the report gives the growth after the warm-up episodes, in MB per episode and as a
percentage of the post-warm-up level. The goal is under 5% over the run: a leak of ~10 MB per build would pile up
to gigabytes in a long-lived worker.
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
from pathlib import Path
from typing import Any


def rss_mb() -> float:
    """This process's resident memory in MB (Linux /proc/self/status; 0 where it is unavailable)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def soak(episodes: int = 100, warmup: int = 3, max_steps: int | None = 20, task: str = "pick_place",
         verifier: Any = None, progress: bool = True) -> dict:
    """Runs `episodes` RoVer episodes (scene seeds from the validation range) and returns the memory report;
    `verifier` reuses a loaded one (default: the default verifier, `load_verifier(None)`)."""
    import numpy as np
    import torch

    from rover_drake.rollout.episode import run_episode
    from rover_drake.rollout.settings import LoopSettings, make_loop, make_verifier
    from rover_drake.tasks.seeds import seeds

    if episodes <= warmup:
        raise ValueError(f"episodes ({episodes}) must exceed warmup ({warmup}) to measure growth after it")
    torch.set_num_threads(1)
    settings = LoopSettings(task=task, N=4, M=8)
    if verifier is None:
        verifier, _ = make_verifier(settings)
    rss = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, desc="soak", unit="ep")
    for seed in seeds("val", episodes):
        loop, _ = make_loop(settings, scene_seed=seed, verifier=verifier)
        run_episode(loop, seed=seed, max_steps=max_steps)
        del loop
        gc.collect()
        rss.append(rss_mb())
        if bar is not None:
            bar.update(1)
            bar.set_postfix(rss_mb=f"{rss[-1]:.0f}")
    if bar is not None:
        bar.close()
    after = np.asarray(rss[warmup - 1:])  # from the end of the warm-up on
    slope = float(np.polyfit(np.arange(len(after)), after, 1)[0]) if len(after) > 1 else 0.0
    growth = float(after[-1] - after[0])
    return {"episodes": episodes, "warmup": warmup, "max_steps": max_steps, "task": task,
            "rss_mb": [round(r, 1) for r in rss], "rss_after_warmup_mb": round(float(after[0]), 1),
            "rss_final_mb": round(float(after[-1]), 1), "growth_mb": round(growth, 2),
            "growth_percent": round(100.0 * growth / max(float(after[0]), 1e-9), 2),
            "slope_mb_per_episode": round(slope, 3), "goal_percent": 5.0,
            "met": bool(100.0 * growth / max(float(after[0]), 1e-9) < 5.0)}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--warmup", type=int, default=3, help="episodes before growth is counted")
    p.add_argument("--max-steps", type=int, default=20, help="ticks per episode (memory, not success, is measured)")
    p.add_argument("--task", default="pick_place")
    p.add_argument("--json", type=Path, default=None, help="write the report here too")


def run(args: argparse.Namespace) -> int:
    report = soak(args.episodes, args.warmup, args.max_steps, args.task, progress=sys.stderr.isatty())
    text = json.dumps({k: v for k, v in report.items()}, indent=1)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(f"soak: {report['episodes']} episodes, RSS {report['rss_after_warmup_mb']} -> {report['rss_final_mb']} MB "
          f"after warm-up ({report['growth_percent']:+.2f}%, {report['slope_mb_per_episode']:+.3f} MB per episode); "
          f"goal < {report['goal_percent']}%: {'met' if report['met'] else 'NOT met'}")
    return 0 if report["met"] else 1
