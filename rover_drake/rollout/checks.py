"""Closed-loop checks of a base policy in the station: a few episodes on validation seeds, for training logs."""

from __future__ import annotations

import time
from typing import Any, Sequence

from rover_drake.rollout.episode import run_episode
from rover_drake.tasks.seeds import seeds


def policy_success(policy: Any, sources: Sequence[tuple[str, str]], episodes: int, max_steps: int | None = None,
                   seed_offset: int = 0) -> dict[str, float]:
    """The base policy alone (its first proposal; chunks run as the selector runs them) on `episodes` validation
    seeds, cycling over the (task, condition) pairs in `sources`. Returns the success rate, the rate per task
    (`rollout_success_<task>`, so that one failing task shows in the curves) and the seconds."""
    from rover_drake.systems.loop import build_loop
    from rover_drake.tasks import get_task

    pairs = sorted({tuple(s) for s in sources if s and s[0]})
    if not pairs:
        raise ValueError("rollouts need the task and condition of the training episodes (meta.json)")
    per_task: dict[str, list[bool]] = {}
    t0 = time.time()
    for i, seed in enumerate(seeds("val", episodes, offset=seed_offset)):
        name, condition = pairs[i % len(pairs)]
        task = get_task(name)
        loop = build_loop(task, task.sample_scene(seed, condition), policy=policy, rover=False)
        per_task.setdefault(name, []).append(bool(run_episode(loop, seed=seed, max_steps=max_steps).success))
    wins = sum(sum(v) for v in per_task.values())
    return {"rollout_success": wins / episodes, "rollout_episodes": episodes, "rollout_s": time.time() - t0,
            **{f"rollout_success_{name}": sum(v) / len(v) for name, v in sorted(per_task.items())}}
