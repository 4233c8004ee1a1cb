#!/usr/bin/env python3
"""Run one pick-and-place episode of the dual-arm station with RoVer in the loop, and print a JSON summary.

    python examples/dual_arm_pick_place.py                 # RoVer: N=8 proposals, M=24 direction-guided
    python examples/dual_arm_pick_place.py --no-rover      # the base policy alone
    python examples/dual_arm_pick_place.py --video run.mp4 --html replay.html

The base policy is the shipped Diffusion Policy (models/checkpoints/dp) where its checkpoint exists, else the task's
scripted expert with Gaussian pose noise (ScriptedNoisyPolicy); `--policy` picks one. The verifier is the default
of `rover_drake.verifiers.factory.load_verifier`: the shipped locator verifier (models/checkpoints/locator), else
the shipped PRM, else an untrained small PRM; `--verifier` takes a PRM's or a locator's checkpoint folder (the
shipped PRM: models/checkpoints/prm_small), prm, or consensus. stderr says which policy and verifier ran. One JSON
line goes to stdout: success, steps, wall_s, sim_s, tick_ms (mean per tick, by stage), ik_stuck_ticks (ticks in
which an arm's differential IK saturated; Drake's per-change warnings about it are not printed), ..., and which
policy and verifier ran.
"""

from __future__ import annotations

import argparse
import json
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
    p.add_argument("--expansion-sigma", type=float, default=None,
                   help="test-time expansion scale (default: the PRM checkpoint's sigma_base)")
    p.add_argument("--refine", type=int, default=0, help="extra refinement rounds around the current best")
    p.add_argument("--verifier", "--prm", dest="verifier", default=None,
                   help="a verifier checkpoint folder (a PRM's such as models/checkpoints/prm_small, or a locator "
                        "verifier's), prm or consensus (default: the shipped locator verifier)")
    p.add_argument("--policy", choices=("dp", "scripted"), default=None,
                   help="base policy: the shipped Diffusion Policy (default where it exists) or the scripted expert "
                        "plus pose noise")
    p.add_argument("--policy-checkpoint", default=None, help="a Diffusion Policy checkpoint folder (--policy dp)")
    p.add_argument("--action-steps", type=int, default=None,
                   help="the Diffusion Policy's executed chunk length Ta (default: its checkpoint's)")
    p.add_argument("--pose-noise", type=float, default=0.3, help="pose-noise std of the scripted base policy")
    p.add_argument("--max-steps", type=int, default=None, help="cap on control ticks (default: task time limit)")
    p.add_argument("--meshcat", action="store_true", help="live 3-D view in Meshcat (runs at real time)")
    p.add_argument("--video", type=Path, default=None, help="write an MP4 of both cameras side by side")
    p.add_argument("--html", type=Path, default=None, help="write a Meshcat replay as one HTML file")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads for the PRM (default 1)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)

    from rover_drake.rollout.episode import run_episode
    from rover_drake.rollout.settings import LoopSettings, make_loop
    from rover_drake.rollout.video import CameraRecorder, write_video

    settings = LoopSettings(task=args.task, condition=args.condition, policy=args.policy,
                            policy_checkpoint=args.policy_checkpoint, action_steps=args.action_steps,
                            pose_noise=args.pose_noise,
                            rover=not args.no_rover, N=args.N, M=args.M, mode=args.mode, alpha_deg=args.alpha,
                            expansion_sigma=args.expansion_sigma, refine_rounds=args.refine, verifier=args.verifier)
    meshcat = None
    if args.meshcat or args.html:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
    loop, notes = make_loop(settings, scene_seed=args.seed, meshcat=meshcat)
    scene = loop.scene
    print(f"base policy: {notes['policy']}; verifier: {notes['verifier']}", file=sys.stderr)

    record = CameraRecorder()

    if args.html:
        meshcat.StartRecording(frames_per_second=1.0 / loop.control_period * 3)
    summary = run_episode(loop, seed=args.seed, max_steps=args.max_steps, on_tick=record if args.video else None,
                          realtime_rate=1.0 if args.meshcat else 0.0, progress=sys.stderr.isatty())
    if args.html:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        args.html.write_text(meshcat.StaticHtml())
        print(f"wrote {args.html}", file=sys.stderr)
    if args.video:
        write_video(args.video, record.frames, fps=1.0 / loop.control_period)
        print(f"wrote {args.video} ({len(record.frames)} frames)", file=sys.stderr)

    out = {"task": args.task, "condition": args.condition, "seed": args.seed, "instruction": scene.instruction,
           **summary.as_dict(), "policy": notes["policy"], "verifier": notes["verifier"]}
    print(json.dumps(out))
    if args.meshcat and sys.stdin.isatty():
        input("Meshcat stays up until you press Enter ...")
    return 0


if __name__ == "__main__":
    sys.exit(main())
