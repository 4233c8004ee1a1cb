"""One short seeded episode whose executed actions are written to a file: run in this process or in another
(`python determinism_episode.py POLICY OUT.npy`), for the determinism test."""

from __future__ import annotations

import sys

import numpy as np


def episode_actions(policy_kind: str, seed: int = 5, ticks: int = 6) -> np.ndarray:
    import torch

    torch.set_num_threads(1)
    from rover_drake.verifiers.prm import PrmConfig, RoVerPrm
    from rover_drake.rollout import run_episode
    from rover_drake.systems.loop import build_loop
    from rover_drake.tasks import get_task
    from rover_drake.tts import TtsConfig

    task = get_task("pick_place")
    scene = task.sample_scene(seed, "seen")
    torch.manual_seed(0)
    prm = RoVerPrm(PrmConfig.preset("tiny", image_size=128, patch_size=16))
    if policy_kind == "scripted":
        from rover_drake.policies import ScriptedNoisyPolicy

        policy = ScriptedNoisyPolicy(task, pose_noise=0.45)
    else:
        from rover_drake.policies.diffusion import DiffusionConfig, DiffusionPolicy

        torch.manual_seed(1)
        policy = DiffusionPolicy(DiffusionConfig.preset("tiny"), device="cpu")
    loop = build_loop(task, scene, policy=policy, prm=prm, config=TtsConfig(num_proposals=4, num_expansions=8))
    port = loop.diagram.GetOutputPort("action")
    actions = []
    run_episode(loop, seed=seed, max_steps=ticks, stop_on_success=False,
                on_tick=lambda k, lp, ctx: actions.append(np.array(port.Eval(ctx))))
    return np.stack(actions)


if __name__ == "__main__":
    np.save(sys.argv[2], episode_actions(sys.argv[1]))
