#!/usr/bin/env python3
"""The base policy with and without RoVer, driven through the gymnasium env, and a JSON summary of both.

    python examples/gym_rover.py                                  # push_button, seed 0, N=8, M=24
    python examples/gym_rover.py --task pick_place --seed 3 --N 4 --M 12

The base policy is the task's scripted expert plus Gaussian pose noise (ScriptedNoisyPolicy). It reads the scene
and object poses, so the env is made with `privileged=True` and the policy gets `policy_observation(obs, info)`
(privileged info is for scripted policies only; the gym observation itself holds only the cameras and the arm
state). RoVer: per step the PRM pre-encodes the observation once, then `rover_select` expands the N proposals
and scores every candidate against that cache. The PRM is the shipped checkpoint when there is one, else an
untrained small PRM (stderr says which). One JSON line goes to stdout: {"base": {...}, "rover": {...}, ...}.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="push_button", help="pick_place, push_button or stack_bowls")
    p.add_argument("--condition", default="seen", help="seen, unseen_object or unseen_position")
    p.add_argument("--seed", type=int, default=0, help="scene seed (env.reset(seed=...)) and sampling seed")
    p.add_argument("--N", type=int, default=8, help="policy proposals per step (RoVer run)")
    p.add_argument("--M", type=int, default=24, help="expanded candidates per step, split across the N")
    p.add_argument("--pose-noise", type=float, default=0.3, help="pose-noise std of the scripted base policy")
    p.add_argument("--max-steps", type=int, default=None, help="cap on env steps (default: the task time limit)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads for the PRM (default 1)")
    return p.parse_args(argv)


def run(env, policy, seed: int, max_steps: int | None, prm=None, config=None) -> dict:
    """One episode through `env`; with `prm` and `config` each action is RoVer's choice among the policy's
    `config.num_proposals` proposals and their expansions, else the policy's single proposal."""
    import numpy as np

    from rover_drake.gym import policy_observation
    from rover_drake.systems.values import HandleScorer, PrmHandle
    from rover_drake.tts import hold_action, rover_select

    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    total, steps, terminated, truncated = 0.0, 0, False, False
    t0 = time.perf_counter()
    while not (terminated or truncated) and (max_steps is None or steps < max_steps):
        full = policy_observation(obs, info)
        if prm is None:
            action = policy.predict_action(full, 1, rng)[0]
        else:
            proposals = policy.predict_action(full, config.num_proposals, rng)
            # encoded once per step, every candidate scored against it (conditioned on the proposals where the
            # PRM takes them: PrmConfig.proposal_context)
            scorer = HandleScorer(PrmHandle(prm, prm.pre_encode(full)))
            res = rover_select(proposals, scorer, config, rng, hold=hold_action(obs["state"]),
                               condition=scorer.condition)
            action = res.action
        obs, reward, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
        total += reward
        steps += 1
    return {"success": bool(info["success"]), "steps": steps, "reward": total, "terminated": bool(terminated),
            "truncated": bool(truncated), "wall_s": round(time.perf_counter() - t0, 3)}


def main(argv=None) -> int:
    args = parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)

    from rover_drake.gym import make_env
    from rover_drake.policies import ScriptedNoisyPolicy
    from rover_drake.rollout.settings import LoopSettings, make_prm, tts_config

    settings = LoopSettings(task=args.task, condition=args.condition, pose_noise=args.pose_noise, N=args.N,
                            M=args.M)
    env = make_env(args.task, args.condition, privileged=True)
    policy = ScriptedNoisyPolicy(args.task, pose_noise=args.pose_noise)
    prm, note = make_prm(settings)
    print(f"PRM: {note}", file=sys.stderr)
    config = tts_config(settings, prm)
    base = run(env, policy, args.seed, args.max_steps)
    rover = run(env, policy, args.seed, args.max_steps, prm=prm, config=config)
    env.close()
    print(json.dumps({"task": args.task, "condition": args.condition, "seed": args.seed, "N": config.num_proposals,
                      "M": config.num_expansions, "base": base, "rover": rover}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
