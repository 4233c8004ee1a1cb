"""ScriptedNoisyPolicy: noise on the pose only, bias, frames, chunks, and clear errors."""

import numpy as np
import pytest

from rover_drake.policies import ScriptedNoisyPolicy, as_chunks, check_policy
from rover_drake.interfaces import rpy_to_matrix
from rover_drake.tts import local_to_world


class FixedTask:
    """An expert that always returns the same action, so the policy's noise can be measured exactly."""

    def __init__(self, action):
        self.action = np.asarray(action, dtype=float)
        self.scenes = []

    def expert_action(self, scene, obs):
        self.scenes.append(scene)
        return self.action.copy()


EXPERT = np.array([0.2, -0.1, 0.05, 0.0, 0.1, -0.2, 1.0])


def _obs(rpy=(0.0, 0.0, 0.0)):
    return {"state": np.array([0.5, 0, 0.9, *rpy, 1, 0], dtype=np.float32), "time": 0.0, "instruction": "x",
            "privileged": {"scene": "the-scene"}}


def test_noise_is_gaussian_on_the_pose_only():
    task = FixedTask(EXPERT)
    pol = ScriptedNoisyPolicy(task, pose_noise=0.3, clip=False)
    a = pol.predict_action(_obs(), 20000, np.random.default_rng(0))
    assert a.shape == (20000, 7)
    assert np.allclose(a[:, :6].mean(0), EXPERT[:6], atol=0.01)
    assert np.allclose(a[:, :6].std(0), 0.3, atol=0.01)
    assert np.all(a[:, 6] == 1.0)
    assert task.scenes[-1] == "the-scene"  # the scene comes from the observation, not from the policy


def test_bias_clip_and_gripper_flips():
    pol = ScriptedNoisyPolicy(FixedTask(EXPERT), pose_noise=0.0, bias=[0.5, 0, 0, 0, 0, 0], gripper_flip_prob=1.0)
    a = pol.predict_action(_obs(), 3, np.random.default_rng(0))
    assert np.allclose(a[:, 0], 0.7) and np.all(a[:, 6] == -1.0)
    pol = ScriptedNoisyPolicy(FixedTask(EXPERT), pose_noise=5.0)
    a = pol.predict_action(_obs(), 100, np.random.default_rng(0))
    assert a[:, :6].max() <= 1.0 and a[:, :6].min() >= -1.0


def test_same_rng_same_proposals():
    pol = ScriptedNoisyPolicy(FixedTask(EXPERT))
    a = pol.predict_action(_obs(), 8, np.random.default_rng(5))
    b = pol.predict_action(_obs(), 8, np.random.default_rng(5))
    assert np.array_equal(a, b)


def test_local_frame_variant_maps_back_to_the_world_expert():
    rpy = (0.3, -0.2, 1.4)
    pol = ScriptedNoisyPolicy(FixedTask(EXPERT), pose_noise=0.0, frame="local")
    a = pol.predict_action(_obs(rpy), 2, np.random.default_rng(0))
    assert not np.allclose(a[0], EXPERT)
    assert np.allclose(local_to_world(a, rpy_to_matrix(np.float32(rpy))), EXPERT[None], atol=1e-6)


def test_per_dimension_pose_noise():
    """Six stds: a zero std leaves that dimension the expert's; a scalar equals six equal stds, draw for draw."""
    pol = ScriptedNoisyPolicy(FixedTask(EXPERT), pose_noise=[0.3, 0.3, 0.3, 0.0, 0.0, 0.3], clip=False)
    a = pol.predict_action(_obs(), 64, np.random.default_rng(0))
    assert np.array_equal(a[:, 3:5], np.broadcast_to(EXPERT[3:5], (64, 2)))
    assert np.all(a[:, [0, 1, 2, 5]].std(axis=0) > 0.15)
    same = ScriptedNoisyPolicy(FixedTask(EXPERT), pose_noise=[0.3] * 6).predict_action(_obs(), 4, np.random.default_rng(1))
    scalar = ScriptedNoisyPolicy(FixedTask(EXPERT), pose_noise=0.3).predict_action(_obs(), 4, np.random.default_rng(1))
    assert np.array_equal(same, scalar)


def test_chunked_variant_shape():
    pol = ScriptedNoisyPolicy(FixedTask(EXPERT), chunk_length=4)
    a = pol.predict_action(_obs(), 3, np.random.default_rng(0))
    assert a.shape == (3, 4, 7)
    assert not np.allclose(a[:, 0], a[:, 1])  # fresh noise per step
    assert as_chunks(a, 3, 4).shape == (3, 4, 7)


def test_bad_arguments_raise_clear_errors():
    with pytest.raises(ValueError, match="pose_noise"):
        ScriptedNoisyPolicy(FixedTask(EXPERT), pose_noise=-1)
    with pytest.raises(ValueError, match="pose_noise must be a finite number >= 0 or 6 of them"):
        ScriptedNoisyPolicy(FixedTask(EXPERT), pose_noise=[0.1, 0.2])
    with pytest.raises(ValueError, match="frame"):
        ScriptedNoisyPolicy(FixedTask(EXPERT), frame="camera")
    with pytest.raises(ValueError, match="bias"):
        ScriptedNoisyPolicy(FixedTask(EXPERT), bias=[1, 2])
    with pytest.raises(ValueError, match="unknown task"):
        ScriptedNoisyPolicy("fly_to_moon")
    pol = ScriptedNoisyPolicy(FixedTask(EXPERT))
    with pytest.raises(ValueError, match="scene"):
        pol.predict_action({"state": np.zeros(8)}, 2, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"expected \[2, 7\]"):
        as_chunks(np.zeros((2, 6)), 2, 1)
    with pytest.raises(ValueError, match="chunk_length"):
        check_policy(type("P", (), {"frame": "world", "chunk_length": 0, "predict_action": lambda *a: None})())
