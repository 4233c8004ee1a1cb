"""The shipped PRMs that see through a frozen locator (models/checkpoints/prm_locator, and prm_locator_hue through
the hue-rotated locator_hue): on first frames of validation scenes at positions they never trained on, their
learned directions point toward the expert's action and their learned reward prefers candidates near the expert,
with no rule of the locator's running. And locator_hue finds blocks of colours no training scene has."""

import numpy as np
import pytest

from rover_drake.interfaces import POSE_DIM
from rover_drake.paths import checkpoints_dir
from rover_drake.tasks import get_task
from rover_drake.verifiers import check_verifier, load_verifier
from rover_drake.verifiers.reference import expert_action
from scene_frames import first_observation

RING = 8  # candidates on a ring around the expert, in x, y


@pytest.fixture(scope="module", params=["prm_locator", "prm_locator_hue"])
def verifier(request):
    v, note = load_verifier(str(checkpoints_dir() / request.param))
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
    # prm_locator: median 0.94 (pick_place) and 0.80 (stack_bowls), prm_locator_hue: 0.81 and 0.79; the expert preferred
    # in 4 of 4 scenes; the same network untrained: median 0.00, preferred in 0 and 3 of 4
    assert np.median(cosines) > 0.7, np.round(cosines, 2)
    assert preferred == len(seeds), preferred


def test_the_hue_rotated_locator_finds_blocks_of_unseen_colours():
    from rover_drake.verifiers.locator.modeling_locator import POINTS, LocatorVerifier

    seeds = range(52500, 52508)  # pick_place unseen_object: orange, purple or cyan blocks of unseen shapes
    frames = [first_observation("pick_place", "unseen_object", seed) for seed in seeds]
    truth = np.array([[scene.object(scene.target.get(role, scene.target["object"])).position[:2] for role in POINTS]
                      for _, scene in frames])
    errors = {}
    for name in ("locator", "locator_hue"):
        v = LocatorVerifier.from_pretrained(checkpoints_dir() / name)
        pts, _ = v.estimate(np.stack([obs["overhead"] for obs, _ in frames]), [obs["instruction"] for obs, _ in frames],
                            np.stack([obs["state"] for obs, _ in frames]).astype(np.float32),
                            np.full(len(frames), v.task_index("pick_place")))
        errors[name] = np.linalg.norm(pts - truth, axis=-1) * 100.0  # [scenes, 2] cm
    # the block: hashed colour words miss it by a median 8.8 cm (the other block, or between the two), grounded
    # and hue-rotated ones by 1.0 cm, nearer in 7 of the 8 scenes
    hue, hashed = errors["locator_hue"][:, 0], errors["locator"][:, 0]
    assert np.median(hue) < 3.0 and np.median(hashed) > 6.0, (np.round(hue, 1), np.round(hashed, 1))
    assert (hue < hashed).sum() >= 6, (np.round(hue, 1), np.round(hashed, 1))
    assert np.median(errors["locator_hue"][:, 1]) < 1.0  # the place square: a seen colour for both
