"""Long runs: loops built with make_loop, run with run_episode and dropped, back to back in one process with no
explicit garbage collection (a user's own loop, an evaluation worker), keep their memory flat."""

import gc

import torch

from rover_drake.rollout.episode import run_episode
from rover_drake.rollout.settings import LoopSettings, make_loop
from rover_drake.rollout.soak import alive_selectors, soak
from rover_drake.verifiers.prm import PrmConfig, RoVerPrm


def test_back_to_back_rover_episodes_do_not_grow_memory():
    torch.manual_seed(0)
    prm = RoVerPrm(PrmConfig.preset("tiny", image_size=128, patch_size=16))
    gc.collect()
    before = alive_selectors()  # loops other tests in this process still hold
    report = soak(episodes=10, warmup=2, max_steps=2, policy="scripted", verifier=prm, progress=False)
    assert len(report["rss_mb"]) == 10 and report["explicit_gc"] is False and report["verifier"] == "a loaded RoVerPrm"
    # Each dropped loop kept ~18 MB until a rare full collection (+32% over these 10 episodes); freed, the
    # growth is under 1%.
    assert report["growth_percent"] < 5.0, report
    assert report["slope_mb_per_episode"] < 3.0, report
    # the last loop only (dropped, not yet collected); was one per episode
    assert report["loops_alive"] - before <= 2, (before, report)


def test_a_plain_user_loop_frees_the_previous_loop():
    settings = LoopSettings(task="push_button", policy="scripted", rover=False, cameras=False)
    gc.collect()
    before = alive_selectors()
    for seed in range(4):
        loop, _ = make_loop(settings, scene_seed=seed)  # rebinding drops the previous loop: no del, no gc
        run_episode(loop, seed=seed, max_steps=1)
        assert alive_selectors() - before == 1, f"episode {seed}: dropped loops' Diagrams are still alive"
