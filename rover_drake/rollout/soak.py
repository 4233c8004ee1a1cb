"""`rover-drake soak`: episodes back to back in one process, and how much resident memory grows.

    rover-drake soak --policy dp --episodes 100 --json soak.json

It runs the path a user's own loop takes: `make_loop` then `run_episode`, one fresh loop per episode (as an
evaluation worker builds them), the previous one dropped by rebinding the name, and no garbage collection of its
own. Resident memory (VmRSS) is read after each episode; the report gives the growth after the warm-up episodes,
in MB per episode and as a percentage of the post-warm-up level, and how many loops' systems are still alive at
the end. The goal is under 5% over the run: a dropped loop that stays in memory (about 5 MB each) piles up to
gigabytes in a long-lived worker.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Callable

GOAL_PERCENT = 5.0


def rss_mb() -> float:
    """This process's resident memory in MB (Linux /proc/self/status; 0 where it is unavailable)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def alive_selectors() -> int:
    """How many RoVerSelectors exist in this process: one per loop whose Diagram is not yet freed."""
    import gc

    from rover_drake.systems.rover_selector import RoVerSelector

    return sum(type(o) is RoVerSelector for o in gc.get_objects())


def soak(episodes: int = 100, warmup: int = 3, max_steps: int | None = 20, task: str = "pick_place",
         policy: str = "dp", rover: bool = True, N: int = 4, M: int = 8, verifier: Any = None,
         progress: bool = True, on_episode: Callable[[dict], None] | None = None) -> dict:
    """Runs `episodes` episodes of `policy` ("dp" or "scripted"; `rover` False: the base policy alone), scene
    seeds from the validation range, and returns the memory report. `on_episode(report)` gets the report so far
    (`done` episodes of `episodes`) after every episode past the warm-up. `verifier` is a loaded verifier or a spec of
    `rover_drake.verifiers.factory.load_verifier` (None: the default verifier)."""
    import torch

    from rover_drake.rollout.episode import run_episode
    from rover_drake.rollout.settings import LoopSettings, make_loop, make_verifier
    from rover_drake.tasks.seeds import seeds

    if int(episodes) != episodes or int(warmup) != warmup or warmup < 1 or episodes <= warmup:
        raise ValueError(f"episodes ({episodes!r}) must be an integer above warmup ({warmup!r}, an integer >= 1) "
                         f"to measure the growth after it")
    torch.set_num_threads(1)
    spec = verifier if verifier is None or isinstance(verifier, str) else None
    settings = LoopSettings(task=task, policy=policy, rover=rover, N=N if rover else 1, M=M if rover else 0,
                            verifier=spec)
    note = "none (the base alone)" if not rover else f"a loaded {type(verifier).__name__}"
    if not rover:
        verifier = None
    elif spec is verifier:
        verifier, note = make_verifier(settings)
    rss = []
    ik_stuck = 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, desc="soak", unit="ep")
    for seed in seeds("val", episodes):
        # rebinding drops the previous loop, as users do
        loop, _ = make_loop(settings, scene_seed=seed, verifier=verifier)
        ik_stuck += run_episode(loop, seed=seed, max_steps=max_steps).ik_stuck_ticks
        rss.append(rss_mb())
        if bar is not None:
            bar.update(1)
            bar.set_postfix(rss_mb=f"{rss[-1]:.0f}")
        if on_episode is not None and len(rss) > warmup:
            on_episode(_report(rss, warmup, max_steps, task, settings, ik_stuck, episodes, note))
    del loop
    if bar is not None:
        bar.close()
    return _report(rss, warmup, max_steps, task, settings, ik_stuck, episodes, note)


def _report(rss: list, warmup: int, max_steps, task: str, settings, ik_stuck: int, episodes: int,
            verifier_note: str) -> dict:
    import numpy as np

    from rover_drake.precision import cpu_model_name

    after = np.asarray(rss[warmup - 1:])  # from the end of the warm-up on
    slope = float(np.polyfit(np.arange(len(after)), after, 1)[0]) if len(after) > 1 else 0.0
    growth = float(after[-1] - after[0])
    percent = 100.0 * growth / max(float(after[0]), 1e-9)
    return {"episodes": episodes, "done": len(rss), "warmup": warmup, "max_steps": max_steps, "task": task,
            "policy": settings.policy, "rover": bool(settings.rover), "N": settings.N, "M": settings.M,
            "verifier": verifier_note,
            "explicit_gc": False, "rss_mb": [round(r, 1) for r in rss],
            "rss_after_warmup_mb": round(float(after[0]), 1),
            "rss_final_mb": round(float(after[-1]), 1), "rss_peak_mb": round(float(after.max()), 1),
            "growth_mb": round(growth, 2), "growth_percent": round(percent, 2),
            "slope_mb_per_episode": round(slope, 3), "loops_alive": alive_selectors(),
            "ik_stuck_ticks": int(ik_stuck), "goal_percent": GOAL_PERCENT, "met": bool(percent < GOAL_PERCENT),
            "cpu": cpu_model_name()}


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", choices=("dp", "scripted"), default="dp",
                   help="base policy: the shipped Diffusion Policy (default) or the scripted expert + noise")
    p.add_argument("--rover", action=argparse.BooleanOptionalAction, default=True,
                   help="RoVer in the loop (N=4, M=8; default); --no-rover: the base policy alone")
    p.add_argument("--verifier", default=None,
                   help="a verifier checkpoint folder, prm, consensus or oracle (default: the default verifier)")
    p.add_argument("--episodes", type=_positive_int, default=100)
    p.add_argument("--warmup", type=_positive_int, default=3, help="episodes before growth is counted")
    p.add_argument("--max-steps", type=_positive_int, default=20,
                   help="ticks per episode (memory, not success, is measured)")
    p.add_argument("--task", default="pick_place")
    p.add_argument("--json", type=Path, default=None, help="write the report here too")


def run(args: argparse.Namespace) -> int:
    def write(report: dict) -> None:  # after every episode too, so that a long run can be read midway
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(report, indent=1) + "\n")

    report = soak(args.episodes, args.warmup, args.max_steps, args.task, policy=args.policy, rover=args.rover,
                  verifier=args.verifier, progress=sys.stderr.isatty(), on_episode=write)
    write(report)
    print(f"soak ({report['policy']}{', RoVer' if report['rover'] else ', base'}): {report['episodes']} episodes, "
          f"RSS {report['rss_after_warmup_mb']} -> {report['rss_final_mb']} MB after warm-up "
          f"({report['growth_percent']:+.2f}%, {report['slope_mb_per_episode']:+.3f} MB per episode); "
          f"goal < {report['goal_percent']}%: {'met' if report['met'] else 'NOT met'}")
    return 0 if report["met"] else 1
