"""The shipped PRM that sees through the frozen locator (models/checkpoints/prm_locator): on first frames of
validation scenes at positions it never trained on, its learned directions point toward the expert's action and
its learned reward prefers candidates near the expert, with no rule of the locator's running."""

import numpy as np
import pytest

from rover_drake.interfaces import POSE_DIM
from rover_drake.paths import checkpoints_dir
from rover_drake.tasks import get_task
from rover_drake.verifiers import check_verifier, load_verifier
from rover_drake.verifiers.reference import expert_action
from scene_frames import first_observation

SHIPPED = checkpoints_dir() / "prm_locator"
RING = 8  # candidates on a ring around the expert, in x, y


@pytest.fixture(scope="module")
def verifier():
    v, note = load_verifier(str(SHIPPED))
    assert "prm" in note.lower(), note
    return v


def _ring(expert: np.ndarray, radius: float) -> np.ndarray:
    """The expert's action [7] with its x, y moved by `radius` in RING directions: [RING, 7]."""
    angles = 2 * np.pi * np.arange(RING) / RING
    ring = np.repeat(np.clip(expert, -1, 1)[None], RING, axis=0)
    ring[:, 0] += radius * np.cos(angles)
    ring[:, 1] += radius * np.sin(angles)
    return ring


def test_it_is_a_verifier_with_its_own_perception(verifier):
    assert verifier.config.perception == "locator"
    check_verifier(verifier)


@pytest.mark.parametrize("task", ["pick_place", "stack_bowls"])
def test_directions_and_rewards_point_at_the_expert_at_unseen_positions(verifier, task):
    cosines, preferred = [], 0
    seeds = range(50060, 50064)
    for seed in seeds:
        obs, _ = first_observation(task, "unseen_position", seed, privileged=True)
        expert = expert_action(get_task(task), obs)
        ring = _ring(expert, 0.3)
        cache = verifier.pre_encode(obs)
        rewards, directions = (np.asarray(x, dtype=np.float64) for x in verifier.score(cache, ring))
        assert rewards.shape == (RING,) and directions.shape == (RING, POSE_DIM)
        assert np.isfinite(rewards).all() and np.isfinite(directions).all()
        toward = np.clip(expert, -1, 1)[None, :2] - ring[:, :2]
        cos = (directions[:, :2] * toward).sum(1) / (np.linalg.norm(directions[:, :2], axis=1)
                                                    * np.linalg.norm(toward, axis=1))
        cosines.extend(cos.tolist())
        near, _ = verifier.score(cache, np.clip(expert, -1, 1)[None])
        preferred += float(np.asarray(near)[0]) > float(np.median(rewards))
    # the shipped weights: median 0.94 (pick_place) and 0.80 (stack_bowls), the expert preferred in 4 of 4 scenes;
    # the same network untrained: median 0.00, preferred in 0 and 3 of 4
    assert np.median(cosines) > 0.7, np.round(cosines, 2)
    assert preferred == len(seeds), preferred
