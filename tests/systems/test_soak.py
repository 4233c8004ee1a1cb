"""A short soak: RoVer loops built, run and dropped back to back keep their memory (no leak per build)."""

import torch

from rover_drake.verifiers.prm import PrmConfig, RoVerPrm
from rover_drake.rollout.soak import soak


def test_back_to_back_rover_episodes_do_not_grow_memory():
    torch.manual_seed(0)
    prm = RoVerPrm(PrmConfig.preset("tiny", image_size=128, patch_size=16))
    report = soak(episodes=8, warmup=2, max_steps=2, verifier=prm, progress=False)
    # a leaking build kept ~17 MB per episode; a clean one well under 1 MB
    assert report["slope_mb_per_episode"] < 3.0, report
    assert len(report["rss_mb"]) == 8
