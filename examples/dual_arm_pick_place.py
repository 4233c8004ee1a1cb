#!/usr/bin/env python3
"""Run one pick-and-place episode of the dual-arm station with RoVer in the loop, and print a JSON summary.

    python examples/dual_arm_pick_place.py                 # RoVer: N=8 proposals, M=24 direction-guided
    python examples/dual_arm_pick_place.py --no-rover      # the base policy alone
    python examples/dual_arm_pick_place.py --video run.mp4 --html replay.html

The base policy is the task's scripted expert with Gaussian pose noise (ScriptedNoisyPolicy); the PRM is the
shipped PRM checkpoint under models/checkpoints/ when there is one, else an untrained small PRM (said so on
stderr). One JSON line goes to stdout: success, steps, wall_s, sim_s, tick_ms (mean per tick, by stage), ...
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="pick_place", help="pick_place, push_button or stack_bowls")
    p.add_argument("--condition", default="seen", help="seen, unseen_object or unseen_position")
    p.add_argument("--seed", type=int, default=0, help="scene and sampling seed")
    p.add_argument("--no-rover", action="store_true", help="run the base policy alone (N=1, M=0, no PRM)")
    p.add_argument("--N", type=int, default=8, help="policy proposals per tick")
    p.add_argument("--M", type=int, default=24, help="expanded candidates per tick, split across the N")
    p.add_argument("--mode", choices=("dg", "random"), default="dg", help="direction-guided or Gaussian expansion")
    p.add_argument("--alpha", type=float, default=30.0, help="cone half-angle, degrees")
    p.add_argument("--sigma", type=float, default=0.1, help="expansion magnitude scale (sigma_base)")
    p.add_argument("--refine", type=int, default=0, help="extra refinement rounds around the current best")
    p.add_argument("--policy-sigma", type=float, default=0.3, help="pose noise of the scripted base policy")
    p.add_argument("--max-steps", type=int, default=None, help="cap on control ticks (default: task time limit)")
    p.add_argument("--meshcat", action="store_true", help="live 3-D view in Meshcat (runs at real time)")
    p.add_argument("--video", type=Path, default=None, help="write an MP4 of both cameras side by side")
    p.add_argument("--html", type=Path, default=None, help="write a Meshcat replay as one HTML file")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads for the PRM (default 1)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    import numpy as np
    import torch

    torch.set_num_threads(args.threads)

    from rover_drake.policies import ScriptedNoisyPolicy
    from rover_drake.systems.loop import build_loop, default_prm, run_loop_episode
    from rover_drake.tasks import get_task
    from rover_drake.tts import TtsConfig

    task = get_task(args.task)
    scene = task.sample_scene(args.seed, args.condition)
    policy = ScriptedNoisyPolicy(task, sigma=args.policy_sigma)
    print(f"base policy: the scripted expert + N(0, {args.policy_sigma}^2) pose noise (no learned policy is shipped)",
          file=sys.stderr)
    prm, config = None, None
    if not args.no_rover:
        prm, what = default_prm()
        print(f"PRM: {what}", file=sys.stderr)
        config = TtsConfig(num_proposals=args.N, num_expansions=args.M, mode=args.mode,
                           alpha=math.radians(args.alpha), sigma=args.sigma, refine_rounds=args.refine)

    meshcat = None
    if args.meshcat or args.html:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
    loop = build_loop(task, scene, policy=policy, prm=prm, config=config, rover=not args.no_rover, meshcat=meshcat)

    frames = []

    def record(k, loop, context):
        images = [np.asarray(loop.diagram.GetOutputPort(f"{c}.rgb_image").Eval(context).data)[:, :, :3]
                  for c in ("overhead", "wrist")]
        frames.append(np.concatenate(images, axis=1))

    if args.html:
        meshcat.StartRecording(frames_per_second=1.0 / loop.control_period * 3)
    summary = run_loop_episode(loop, seed=args.seed, max_steps=args.max_steps,
                               on_tick=record if args.video else None, realtime_rate=1.0 if args.meshcat else 0.0,
                               progress=sys.stderr.isatty())
    if args.html:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        args.html.write_text(meshcat.StaticHtml())
        print(f"wrote {args.html}", file=sys.stderr)
    if args.video:
        write_video(args.video, frames, fps=1.0 / loop.control_period)
        print(f"wrote {args.video} ({len(frames)} frames)", file=sys.stderr)

    out = {"task": args.task, "condition": args.condition, "seed": args.seed, "instruction": scene.instruction,
           **summary.as_dict()}
    print(json.dumps(out))
    if args.meshcat and sys.stdin.isatty():
        input("Meshcat stays up until you press Enter ...")
    return 0


def write_video(path: Path, frames, fps: float, scale: int = 3) -> None:
    """Both cameras side by side as an MP4 (OpenCV, mp4v), each pixel scaled up `scale` times."""
    import cv2

    if not frames:
        raise ValueError("no frames to write")
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w * scale, h * scale))
    if not writer.isOpened():
        raise ValueError(f"OpenCV cannot write an MP4 to {path}")
    try:
        for f in frames:
            big = cv2.resize(f, (w * scale, h * scale), interpolation=cv2.INTER_NEAREST)
            writer.write(cv2.cvtColor(big, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()


if __name__ == "__main__":
    sys.exit(main())
