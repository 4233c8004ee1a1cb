"""Measures the scripted experts' success rates: `python -m rover_drake.rollout.measure_experts [--episodes 50]`.

Runs every task-condition for seeds 0..E-1 without rendering (the experts do not look at the cameras) and
prints one line per task-condition plus the seeds that failed, so a failure can be replayed with `run_expert_episode`.
"""

from __future__ import annotations

import argparse
import time

from tqdm import tqdm

from rover_drake.rollout.episode import run_expert_episode
from rover_drake.tasks import get_task, task_conditions


def measure(task: str, condition: str, episodes: int, first_seed: int = 0) -> dict:
    """Success rate of the scripted expert on seeds first_seed .. first_seed + episodes - 1."""
    t0 = time.time()
    ok, failed_seeds, steps = 0, [], 0
    for seed in tqdm(range(first_seed, first_seed + episodes), desc=f"{task}/{condition}", leave=False):
        r = run_expert_episode(get_task(task), condition, seed, render=False)
        steps += r.steps
        if r.success:
            ok += 1
        else:
            failed_seeds.append((seed, "fell" if r.failed else "timeout"))
    return {"task": task, "condition": condition, "episodes": episodes, "success": ok / episodes,
            "mean_steps": steps / episodes, "failed": failed_seeds, "wall_s": time.time() - t0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--task", default=None, help="only this task")
    ap.add_argument("--condition", default=None, help="only this condition")
    args = ap.parse_args(argv)
    for task, cond in task_conditions():
        if (args.task and task != args.task) or (args.condition and cond != args.condition):
            continue
        m = measure(task, cond, args.episodes, args.first_seed)
        print(f"{task:12s} {cond:16s} success {100 * m['success']:5.1f}% of {m['episodes']}  "
              f"mean steps {m['mean_steps']:.1f}  wall {m['wall_s']:.0f}s  failed {m['failed']}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
