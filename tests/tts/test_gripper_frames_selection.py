"""Gripper vote, frame conversion round trip and selection with NaN handling."""

import numpy as np
import pytest

from rover_drake.interfaces import rpy_to_matrix
from rover_drake.tts import (
    FALLBACK_BEST_FINITE,
    FALLBACK_FIRST_PROPOSAL,
    FALLBACK_NONE,
    apply_gripper,
    gripper_vote,
    local_to_world,
    select_best,
    world_to_local,
)


def _props(gs):
    p = np.zeros((len(gs), 7))
    p[:, 6] = gs
    return p


def test_gripper_majority_wins():
    assert gripper_vote(_props([1.0, 0.5, -1.0])) == pytest.approx(0.75)
    assert gripper_vote(_props([-1.0, -0.4, 1.0])) == pytest.approx(-0.7)
    assert gripper_vote(_props([0.0, -1.0, 0.0])) == pytest.approx(0.0)  # g = 0 votes close


def test_gripper_tie_goes_to_sign_of_mean_and_zero_mean_closes():
    assert gripper_vote(_props([1.0, -0.2])) == pytest.approx(1.0)
    assert gripper_vote(_props([0.2, -1.0])) == pytest.approx(-1.0)
    assert gripper_vote(_props([0.5, -0.5])) == pytest.approx(0.5)


def test_gripper_ignores_nonfinite_and_raises_without_votes():
    assert gripper_vote(_props([np.nan, -1.0])) == pytest.approx(-1.0)
    with pytest.raises(ValueError, match="finite gripper"):
        gripper_vote(_props([np.nan]))
    with pytest.raises(ValueError, match=r"\[N, 7\]"):
        gripper_vote(np.zeros((3, 6)))


def test_apply_gripper_gives_every_candidate_the_voted_value():
    c = apply_gripper(_props([0.3, -0.5, 1.0]), 0.8)
    assert c[:, 6].tolist() == [0.8, 0.8, 0.8]
    assert np.array_equal(c[:, :6], _props([0.3, -0.5, 1.0])[:, :6])  # the pose is untouched


def test_gripper_vote_is_in_range_and_keeps_its_side():
    assert gripper_vote(_props([-1.1, -3.0, 0.5])) == -1.0
    assert gripper_vote(_props([1e30, -0.2, 0.4])) == 1.0


def test_rpy_matches_drake_rollpitchyaw():
    from pydrake.math import RollPitchYaw

    rng = np.random.default_rng(0)
    for _ in range(10):
        rpy = rng.uniform(-np.pi, np.pi, 3) * np.array([1, 0.45, 1])
        assert np.allclose(rpy_to_matrix(rpy), RollPitchYaw(rpy).ToRotationMatrix().matrix(), atol=1e-12)


def test_local_world_round_trip_and_convention():
    rng = np.random.default_rng(1)
    R = rpy_to_matrix([0.3, -0.7, 2.0])
    a = rng.uniform(-1, 1, size=(5, 3, 7))
    w = local_to_world(a, R)
    assert np.allclose(world_to_local(w, R), a)
    assert np.array_equal(w[..., 6], a[..., 6])
    # Local translation along the end effector's own x axis is the first column of R_WE in the world.
    e = np.zeros(7)
    e[0] = 1.0
    assert np.allclose(local_to_world(e, R)[:3], R[:, 0])
    # Rotation convention: R_WE exp(r_E) == exp(R_WE r_E) R_WE.
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RotationMatrix

    def exp(r):  # a rotation vector's matrix, via Drake's angle-axis
        angle = np.linalg.norm(r)
        return RotationMatrix(AngleAxis(angle, r / angle)).matrix()

    r_e = np.array([0.1, -0.05, 0.08])
    e = np.zeros(7)
    e[3:6] = r_e
    r_w = local_to_world(e, R)[3:6]
    assert np.allclose(R @ exp(r_e), exp(r_w) @ R)
    assert not np.allclose(R @ exp(r_e), exp(r_e) @ R)  # the check tells the frames apart


def test_frame_conversion_rejects_bad_shapes():
    with pytest.raises(ValueError, match="7"):
        local_to_world(np.zeros((2, 6)), np.eye(3))
    with pytest.raises(ValueError, match="3x3"):
        local_to_world(np.zeros((2, 7)), np.eye(4))


def test_select_best():
    assert select_best(np.array([0.1, 0.5, 0.2])) == (1, FALLBACK_NONE)
    assert select_best(np.array([0.1, np.nan, np.inf, 0.3])) == (3, FALLBACK_BEST_FINITE)
    assert select_best(np.array([np.nan, -np.inf]), first_proposal=0) == (0, FALLBACK_FIRST_PROPOSAL)
    assert select_best(np.array([0.5, 0.5])) == (0, FALLBACK_NONE)  # ties keep the earlier (policy) candidate
