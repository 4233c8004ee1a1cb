"""The shipped Diffusion Policy (models/checkpoints/dp): the default base, a loadable checkpoint within the size
limit, and a policy that follows the instruction where only the instruction can say what to do."""

import numpy as np
import pytest
import torch

from rover_drake.paths import checkpoints_dir
from rover_drake.policies.diffusion import DiffusionPolicy
from rover_drake.rollout import settings as loop_settings

SHIPPED = checkpoints_dir() / "dp"
torch.set_num_threads(1)


@pytest.fixture(scope="module")
def shipped():
    return DiffusionPolicy.from_pretrained(SHIPPED, device="cpu")


def test_the_shipped_dp_is_the_default_base(monkeypatch):
    monkeypatch.delenv(loop_settings.DEFAULT_POLICY_ENV, raising=False)
    assert loop_settings.default_policy_kind() == "dp"
    monkeypatch.setenv(loop_settings.DEFAULT_POLICY_ENV, "scripted")
    assert loop_settings.default_policy_kind() == "scripted"
    monkeypatch.setenv(loop_settings.DEFAULT_POLICY_ENV, "diffusion")
    with pytest.raises(ValueError, match="expected one of"):
        loop_settings.default_policy_kind()


def test_the_checkpoint_is_small_and_complete(shipped):
    assert sum(f.stat().st_size for f in SHIPPED.iterdir()) < 50e6
    for name in ("config.json", "model.safetensors", "README.md", "curves.png"):
        assert (SHIPPED / name).is_file(), name
    cfg = shipped.config
    assert cfg.image_film and cfg.n_action_steps == shipped.chunk_length == 4
    assert float(shipped.model.action_max[0]) > float(shipped.model.action_min[0])  # statistics were saved


@pytest.fixture(scope="module")
def push_button_env():
    from rover_drake.gym import make_env

    env = make_env("push_button", "seen", seed_range="val")  # one diagram, reset per seed
    yield env
    env.close()


@pytest.mark.parametrize("seed", [50_000, 50_001, 50_002])
def test_it_heads_for_the_button_it_is_told_to_push(shipped, push_button_env, seed):
    """At the first tick the arm is at home: only the words say which of the two buttons is meant. The mean
    proposal's xy step points at the named button, and at the other one when the instruction names that one."""
    from rover_drake.tasks import get_task

    obs, info = push_button_env.reset(seed=seed)
    scene = get_task("push_button").sample_scene(seed, "seen")
    named = scene.object(scene.target["object"])
    other = next(o for o in scene.objects if o.name != named.name and o.kind == named.kind)
    gripper = np.asarray(obs["state"][:2], dtype=float)
    for target, words in ((named, info["instruction"]), (other, f"push the {other.color} button")):
        o = {"overhead": obs["overhead"], "wrist": obs["wrist"], "state": obs["state"], "instruction": words}
        step = shipped.predict_action(o, 8, np.random.default_rng(seed))[:, 0, :2].mean(0)
        cos = {ob.name: float(step @ (np.asarray(ob.position[:2]) - gripper)
                              / np.linalg.norm(step) / np.linalg.norm(np.asarray(ob.position[:2]) - gripper))
               for ob in (named, other)}
        assert cos[target.name] > 0.7 and cos[target.name] > cos[next(n for n in cos if n != target.name)], \
            (words, cos)
