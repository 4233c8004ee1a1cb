#!/usr/bin/env python3
"""The base policy with and without RoVer, driven through the gymnasium env, and a JSON summary of both.

    python examples/gym_rover.py                                  # push_button, seed 0, N=8, M=24
    python examples/gym_rover.py --task pick_place --seed 3 --N 4 --M 12
    python examples/gym_rover.py --policy scripted --verifier models/checkpoints/prm_small

The base policy (`--policy`) is the shipped Diffusion Policy where its checkpoint exists, else the task's scripted
expert plus Gaussian pose noise (ScriptedNoisyPolicy). The scripted expert reads the scene and object poses, so the
env is made with `privileged=True` and the policy gets `policy_observation(obs, info)` (privileged info is for
scripted policies only; the gym observation itself holds only the cameras and the arm state). The Diffusion Policy
sees its last `n_obs_steps` observations stacked, oldest first, and executes its chosen chunk step by step, as in
the Drake loop. RoVer: per selection the verifier pre-encodes the observation once, then `rover_select` expands
the N proposals (first actions of the chunks) and scores every candidate against that cache. The verifier
(`--verifier`, a `load_verifier` spec) defaults to the shipped locator verifier, else the shipped PRM, else an
untrained small PRM (stderr says which). One JSON line goes to stdout: {"base": {...}, "rover": {...},
"policy": ..., "verifier": ..., ...}.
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
    p.add_argument("--policy", choices=("dp", "scripted"), default=None,
                   help="base policy: the shipped Diffusion Policy (default where it exists) or the scripted expert "
                        "plus pose noise")
    p.add_argument("--verifier", "--prm", dest="verifier", default=None,
                   help="a verifier checkpoint folder (a PRM's such as models/checkpoints/prm_small, or a locator "
                        "verifier's), prm or consensus (default: the shipped locator verifier)")
    p.add_argument("--N", type=int, default=8, help="policy proposals per step (RoVer run)")
    p.add_argument("--M", type=int, default=24, help="expanded candidates per step, split across the N")
    p.add_argument("--pose-noise", type=float, default=0.3, help="pose-noise std of the scripted base policy")
    p.add_argument("--max-steps", type=int, default=None, help="cap on env steps (default: the task time limit)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads for the verifier (default 1)")
    return p.parse_args(argv)


def with_history(frames: list, to: int) -> dict:
    """The newest observation with the last `to` frames' images and states stacked, oldest first (the first frame
    repeated at the episode's start), as PolicySystem gives a policy with n_obs_steps > 1."""
    import numpy as np

    from rover_drake.systems.policy_system import HISTORY_KEYS

    if to <= 1:
        return frames[-1]
    recent = frames[-to:]
    recent = [recent[0]] * (to - len(recent)) + recent
    return {**frames[-1], **{key: np.stack([f[key] for f in recent]) for key in HISTORY_KEYS}}


def run(env, policy, seed: int, max_steps: int | None, verifier=None, config=None) -> dict:
    """One episode through `env`; with `verifier` and `config` each selection is RoVer's choice among the policy's
    `config.num_proposals` proposals and their expansions, else the policy's single proposal. A chunked policy's
    chosen chunk then executes step by step."""
    import numpy as np

    from rover_drake.gym import policy_observation
    from rover_drake.policies.base import as_chunks
    from rover_drake.systems.values import HandleScorer, PrmHandle
    from rover_drake.tts import hold_action, rover_select

    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    to, T = int(getattr(policy, "n_obs_steps", 1)), int(policy.chunk_length)
    frames, plan = [], []
    total, steps, terminated, truncated = 0.0, 0, False, False
    t0 = time.perf_counter()
    while not (terminated or truncated) and (max_steps is None or steps < max_steps):
        full = policy_observation(obs, info)
        frames = (frames + [full])[-max(to, 1):]
        if not plan:
            n = 1 if verifier is None else config.num_proposals
            chunks = as_chunks(policy.predict_action(with_history(frames, to), n, rng), n, T)  # [n, T, 7]
            if verifier is None:
                plan = list(chunks[0])
            else:
                # encoded once per selection, every candidate scored against it (conditioned on the proposals
                # where the verifier takes them)
                scorer = HandleScorer(PrmHandle(verifier, verifier.pre_encode(full)))
                res = rover_select(chunks[:, 0], scorer, config, rng, hold=hold_action(obs["state"]),
                                   condition=scorer.condition)
                chunk = chunks[res.chosen_parent].copy() if res.chosen_parent >= 0 else res.action[None].copy()
                chunk[0] = res.action
                plan = list(chunk)
        action = plan.pop(0)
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
    from rover_drake.rollout.settings import LoopSettings, make_policy, make_verifier, tts_config
    from rover_drake.tasks import get_task

    settings = LoopSettings(task=args.task, condition=args.condition, policy=args.policy, pose_noise=args.pose_noise,
                            N=args.N, M=args.M, verifier=args.verifier)
    env = make_env(args.task, args.condition, privileged=True)
    policy, policy_note = make_policy(settings, get_task(args.task))
    verifier, note = make_verifier(settings)
    print(f"base policy: {policy_note}; verifier: {note}", file=sys.stderr)
    config = tts_config(settings, verifier)
    base = run(env, policy, args.seed, args.max_steps)
    rover = run(env, policy, args.seed, args.max_steps, verifier=verifier, config=config)
    env.close()
    print(json.dumps({"task": args.task, "condition": args.condition, "seed": args.seed, "N": config.num_proposals,
                      "M": config.num_expansions, "policy": policy_note, "verifier": note, "base": base,
                      "rover": rover}))
    return 0

if __name__ == "__main__":
    sys.exit(main())
