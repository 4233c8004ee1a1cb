"""Evaluation: the same seeded scenes run under several methods (the base policy alone, RoVer direction-guided,
RoVer with random expansion), in worker processes, one JSON line per finished episode.

Resumable: `results.jsonl` is appended one whole line per episode, and a rerun skips every (method, task,
condition, seed) already there. Threads give no speed-up with Python systems in the loop, so parallel rollouts use processes.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

# keys added to EvalConfig later: a results folder written before them ran with these values
DEFAULTS_OF_NEWER_KEYS = {"dtype": "fp32"}  # before the dtype setting, everything was fp32
# method -> (RoVer on, expansion mode)
METHODS = {"base": (False, "dg"), "rover_dg": (True, "dg"), "rover_random": (True, "random")}


@dataclass(frozen=True)
class EvalConfig:
    """What to evaluate. `methods`: "base" (the policy's first proposal alone), "rover_dg" and "rover_random"
    (RoVer with direction-guided or random expansion, at the same N and M)."""

    task: str = "pick_place"
    conditions: tuple = ("seen",)
    episodes: int = 10
    seed: int = 0
    methods: tuple = tuple(METHODS)
    N: int = 8
    M: int = 24
    alpha_deg: float = 30.0
    expansion_sigma: float | None = None  # None: the PRM checkpoint's sigma_base
    pose_noise: float = 0.3
    prm: str | None = None  # a checkpoint folder; None: the shipped default (or an untrained PRM, said so)
    max_steps: int | None = None
    dtype: str = "auto"  # the PRM's scoring dtype: auto = bf16 only where native (rover_drake/prm/precision.py)

    def __post_init__(self) -> None:
        from rover_drake.prm.precision import check_dtype_name
        from rover_drake.tasks import get_task

        check_dtype_name(self.dtype)

        task = get_task(self.task)  # raises on an unknown name, listing the known ones
        for c in self.conditions:
            if c not in task.conditions:
                raise ValueError(f"unknown condition {c!r} for task {self.task!r}; expected one of {task.conditions}")
        for m in self.methods:
            if m not in METHODS:
                raise ValueError(f"unknown method {m!r}; expected some of {tuple(METHODS)}")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")


def episode_keys(config: EvalConfig) -> list[tuple[str, str, int]]:
    """(method, condition, seed) for every episode, in a fixed order; episode i of a condition uses seed + i."""
    return [(method, cond, config.seed + i) for cond in config.conditions for i in range(config.episodes)
            for method in config.methods]


def _key(row: dict) -> tuple[str, str, str, int]:
    return (row["method"], row["task"], row["condition"], int(row["seed"]))


def load_results(path: Path) -> list[dict]:
    """The finished episodes in `path`; a torn last line (an interrupted write) is ignored."""
    rows = []
    if not path.is_file():
        return rows
    with path.open() as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # only the last line can be torn; it is rerun
    return rows


def loop_settings(cfg: EvalConfig, method: str, condition: str):
    """The LoopSettings of one method on one condition."""
    from rover_drake.rollout.settings import LoopSettings

    rover, mode = METHODS[method]
    return LoopSettings(task=cfg.task, condition=condition, pose_noise=cfg.pose_noise, rover=rover, N=cfg.N,
                        M=cfg.M, mode=mode, alpha_deg=cfg.alpha_deg, expansion_sigma=cfg.expansion_sigma,
                        prm=cfg.prm, prm_dtype=cfg.dtype)


def run_one(config_dict: dict, method: str, condition: str, seed: int) -> dict:
    """One episode in this process (the worker entry point). Returns the result row."""
    import torch

    torch.set_num_threads(1)  # one process per core
    from rover_drake.rollout.episode import run_episode
    from rover_drake.rollout.settings import make_loop

    cfg = EvalConfig(**config_dict)
    loop, notes = make_loop(loop_settings(cfg, method, condition), scene_seed=seed)
    result = run_episode(loop, seed=seed, max_steps=cfg.max_steps)
    row = {"method": method, "task": cfg.task, "condition": condition, "seed": seed, "prm": notes["prm"]}
    row.update(result.as_dict())
    return row


def evaluate(config: EvalConfig, out_dir: str | Path, workers: int = 1, progress: bool = True) -> list[dict]:
    """Runs every episode of `config` not yet in `out_dir/results.jsonl`, and returns all rows.

    Also writes `out_dir/config.json` (a rerun with a different config into the same folder is refused, so
    that results of two settings never mix) and, at the end, `summary.json`, `report.md` and `success.png`.
    """
    from tqdm import tqdm

    from rover_drake.eval.report import write_report

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg_path = out / "config.json"
    cfg_dict = asdict(config)
    cfg_json = json.loads(json.dumps(cfg_dict))
    if cfg_path.is_file():
        old = json.loads(cfg_path.read_text())
        changed = {k for k in set(old) | set(cfg_json)
                   if k not in ("episodes", "conditions", "methods")
                   and old.get(k, DEFAULTS_OF_NEWER_KEYS.get(k)) != cfg_json.get(k)}
        if changed:
            raise ValueError(f"{out} holds results of another setting ({sorted(changed)} differ); "
                             "use a new --out folder")
    cfg_path.write_text(json.dumps(cfg_json, indent=2))
    results_path = out / "results.jsonl"
    rows = load_results(results_path)
    done = {_key(r) for r in rows}
    todo = [k for k in episode_keys(config) if (k[0], config.task, k[1], k[2]) not in done]
    bar = tqdm(total=len(todo), desc=f"eval {config.task}", unit="ep", disable=not progress)
    with results_path.open("a") as f:
        def record(row: dict) -> None:
            f.write(json.dumps(row) + "\n")
            f.flush()
            os.fsync(f.fileno())
            rows.append(row)
            bar.update(1)
            bar.set_postfix_str(f"{row['method']} {row['condition']} seed {row['seed']}: "
                                f"{'ok' if row['success'] else 'fail'}")

        if workers <= 1:
            for method, cond, seed in todo:
                record(run_one(cfg_dict, method, cond, seed))
        else:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                futures = [pool.submit(run_one, cfg_dict, method, cond, seed) for method, cond, seed in todo]
                for fut in as_completed(futures):
                    record(fut.result())
    bar.close()
    write_report(rows, out)
    return rows


def add_arguments(p) -> None:
    p.add_argument("--task", default="pick_place")
    p.add_argument("--conditions", nargs="+", default=["seen"])
    p.add_argument("--episodes", type=int, default=10, help="episodes per condition and method")
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed + i, the same scene for every method")
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=tuple(METHODS))
    p.add_argument("--N", type=int, default=8)
    p.add_argument("--M", type=int, default=24)
    p.add_argument("--alpha", type=float, default=30.0, help="cone half-angle, degrees")
    p.add_argument("--expansion-sigma", type=float, default=None,
                   help="test-time expansion scale (default: the PRM checkpoint's sigma_base)")
    p.add_argument("--pose-noise", type=float, default=0.3, help="the scripted noisy policy's pose-noise std")
    p.add_argument("--prm", default=None, help="PRM checkpoint folder (default: the shipped one)")
    p.add_argument("--max-steps", type=int, default=None)
    p.add_argument("--dtype", choices=("auto", "fp32", "bf16"), default="auto",
                   help="PRM scoring dtype (auto: bf16 only where the CPU has it natively or on CUDA, else fp32); "
                        "each worker process runs 1 torch thread")
    p.add_argument("--workers", type=int, default=max(1, min(2, os.cpu_count() or 1)))
    p.add_argument("--out", required=True, help="results folder (rerun to resume)")


def run(args) -> int:
    config = EvalConfig(task=args.task, conditions=tuple(args.conditions), episodes=args.episodes, seed=args.seed,
                        methods=tuple(args.methods), N=args.N, M=args.M, alpha_deg=args.alpha,
                        expansion_sigma=args.expansion_sigma, pose_noise=args.pose_noise, prm=args.prm,
                        max_steps=args.max_steps, dtype=args.dtype)
    rows = evaluate(config, args.out, workers=args.workers)
    print((Path(args.out) / "report.md").read_text())
    return 0 if rows else 1
