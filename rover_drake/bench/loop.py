"""`rover-drake bench loop`: the closed loop's tick breakdown and real-time factor, RoVer against the base policy.

Setting: the pick-and-place scene, both 128x128 cameras, 10 Hz, the base policy (`--policy dp|scripted`; the
shipped Diffusion Policy where it exists, else the scripted expert plus pose noise), the small PRM
(`--verifier prm`, the default here: the shipped checkpoint when present; speed does not depend on the weights;
any `load_verifier` spec may be timed instead), N=8 proposals and M=24
direction-guided expansions. The same run then drives the base policy alone (N=1, M=0, no PRM) over the same
number of ticks, and reports the ratios. Both runs start with a short warm-up episode that is not timed.
`tick_ms` is the mean per selection tick (render, policy, PRM, ...); `selection_ms_per_tick` spreads it over all
ticks and `outside_selection_ms_per_tick` is the rest of the wall time per tick: the simulation, history-frame
renders, the diagram's glue.

`--threads` defaults to `rover_drake.threads.default_threads()`, the cores actually free (CPU affinity minus the
1-minute load average, at least 1). `--dtype` (default auto) is the PRM's scoring dtype: bf16 only where it is
native (avx512_bf16/amx_bf16 CPUs, CUDA), else fp32 (rover_drake/precision.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
from pathlib import Path
from typing import Any

from rover_drake.rollout.episode import TIMING_KEYS


def bench_loop(task: str = "pick_place", steps: int = 50, seed: int = 0, N: int = 8, M: int = 24, mode: str = "dg",
               threads: int | None = None, warmup_steps: int = 3, policy: str | None = None,
               dtype: str = "auto", policy_checkpoint: str | None = None,
               action_steps: int | None = None, dp_time_major: bool = True,
               verifier: str | None = "prm") -> dict[str, Any]:
    """Runs RoVer and the base policy for `steps` ticks each and returns the report (see the module doc)."""
    import torch

    from rover_drake.rollout.episode import run_episode
    from rover_drake.rollout.settings import LoopSettings, make_loop, make_verifier

    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    from rover_drake.threads import default_threads

    torch.set_num_threads(int(threads) if threads is not None else default_threads())
    settings = LoopSettings(task=task, policy=policy, pose_noise=0.3, N=N, M=M, mode=mode, prm_dtype=dtype,
                            policy_checkpoint=policy_checkpoint, action_steps=action_steps,
                            dp_time_major=dp_time_major, verifier=verifier)
    prm, prm_what = make_verifier(settings)
    runs = {}
    for name, rover in (("rover", True), ("base", False)):
        loop, _ = make_loop(dataclasses.replace(settings, rover=rover), scene_seed=seed, verifier=prm)
        run_episode(loop, seed=seed, max_steps=warmup_steps, stop_on_success=False, stop_on_failure=False)
        s = run_episode(loop, seed=seed, max_steps=steps, stop_on_success=False, stop_on_failure=False)
        wall_ms = 1e3 * s.wall_s / max(s.steps, 1)
        selected_ms = s.tick_ms.get("total", 0.0) * s.selections / max(s.steps, 1)
        runs[name] = {"real_time_factor": s.real_time_factor, "wall_s": s.wall_s, "sim_s": s.sim_s,
                      "steps": s.steps, "tick_ms": {k: s.tick_ms.get(k, 0.0) for k in TIMING_KEYS},
                      "wall_ms_per_tick": wall_ms, "selection_ticks": s.selections,
                      # per tick: the selections' measured parts, and the rest (the simulation, the renders of
                      # history frames, the diagram's glue), which tick_ms does not show
                      "selection_ms_per_tick": selected_ms, "outside_selection_ms_per_tick": wall_ms - selected_ms,
                      "N": s.N, "M": s.M}
    rv, base = runs["rover"], runs["base"]
    goal = 0.5 if settings.policy == "dp" else 1.0
    return {
        "real_time_factor": rv["real_time_factor"],
        "tick_ms": rv["tick_ms"],
        "rover": rv,
        "base": base,
        "ratio": {
            "wall_rover_over_base": rv["wall_s"] / base["wall_s"],
            "real_time_factor_base_over_rover": base["real_time_factor"] / rv["real_time_factor"],
            "tick_total_rover_over_base": rv["tick_ms"]["total"] / max(base["tick_ms"]["total"], 1e-9),
        },
        # the DP's goal is half real time (its denoising runs every chunk); the scripted base's is real time
        "target": {"real_time_factor_at_least": goal, "met": bool(rv["real_time_factor"] >= goal)},
        "setting": {"task": task, "policy": settings.policy, "policy_checkpoint": policy_checkpoint,
                    "action_steps": action_steps, "dp_time_major": dp_time_major, "seed": seed,
                    "steps": steps, "N": N, "M": M, "mode": mode, "control_hz": 10,
                    "cameras": ["overhead", "wrist"], "verifier": prm_what, "torch_threads": torch.get_num_threads(),
                    "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
                    "torch_cpu_capability": str(torch.backends.cpu.get_cpu_capability()),
                    "device": str(getattr(prm, "device", "cpu")), "prm_dtype": dtype,
                    "prm_dtype_chosen": str(getattr(prm, "compute_dtype", "n/a"))},
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", type=Path, default=None, help="write the report here (also printed)")
    parser.add_argument("--task", default="pick_place")
    parser.add_argument("--steps", type=int, default=50, help="control ticks per run (default 50 = 5 sim s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--N", type=int, default=8)
    parser.add_argument("--M", type=int, default=24)
    parser.add_argument("--mode", choices=("dg", "random"), default="dg")
    parser.add_argument("--policy", choices=("dp", "scripted"), default=None,
                        help="base policy (default: the shipped Diffusion Policy where it exists)")
    parser.add_argument("--policy-checkpoint", default=None,
                        help="a Diffusion Policy folder (default: the shipped one)")
    parser.add_argument("--action-steps", type=int, default=None,
                        help="the Diffusion Policy's executed chunk length Ta (default: its checkpoint's)")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch CPU threads (default: the cores actually free; with 2 OpenMP threads on a busy "
                             "2-core machine the PRM slows down many times over)")
    parser.add_argument("--dtype", choices=("auto", "fp32", "bf16"), default="auto", help="PRM scoring dtype")
    parser.add_argument("--verifier", "--prm", dest="verifier", default="prm",
                        help="the verifier timed: prm (the shipped PRM, default), a PRM's or a locator verifier's "
                             "checkpoint folder, or consensus (rover_drake.verifiers.factory.load_verifier)")
    parser.add_argument("--dp-time-major", action=argparse.BooleanOptionalAction, default=True,
                        help="the Diffusion Policy's U-Net in its time-major form (default); --no-dp-time-major: "
                             "PyTorch's conv layers")


def run(args: argparse.Namespace) -> int:
    report = bench_loop(task=args.task, steps=args.steps, seed=args.seed, N=args.N, M=args.M, mode=args.mode,
                        threads=args.threads, policy=args.policy, dtype=args.dtype,
                        policy_checkpoint=args.policy_checkpoint, action_steps=args.action_steps,
                        dp_time_major=args.dp_time_major, verifier=args.verifier)
    text = json.dumps(report, indent=2)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    rv = report["rover"]
    print(f"RoVer N={rv['N']} M={rv['M']}: real-time factor {report['real_time_factor']:.2f}, tick "
          f"{rv['tick_ms']['total']:.1f} ms; base alone {report['base']['real_time_factor']:.2f}x real time",
          file=sys.stderr)
    return 0
