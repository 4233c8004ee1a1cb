"""The steered target of the locator verifier's rule and its scores: pure numpy."""

import numpy as np
import pytest

from rover_drake.verifiers.locator.steering import steered_target, target_scores

M = np.array([0.5, 0.0, -0.3, 0.1, 0.0, 0.2])  # the proposals' mean pose
E = np.array([0.0, 0.8, -0.9, -0.4, 0.3, 0.0])  # the verifier's estimate: elsewhere in x, y


def test_the_target_moves_the_mean_by_the_gain_in_x_y_only():
    t, w = steered_target(M, E, gain=0.5)
    assert w == 0.5
    np.testing.assert_allclose(t[:2], [0.25, 0.4])
    np.testing.assert_allclose(t[2:], M[2:])  # z and the rotation stay at the policy's mean
    np.testing.assert_allclose(steered_target(M, E, gain=1.0)[0][:2], E[:2])
    np.testing.assert_allclose(steered_target(M, E, gain=0.0)[0], M)


def test_the_agreement_gate_keeps_the_mean_only_where_both_move_alike():
    agreeing = np.array([0.45, 0.1, 0.9, 0.0, 0.0, 0.0])  # cos(m_xy, e_xy) = 0.976
    t, w = steered_target(M, agreeing, agree_cos=0.7)
    assert w == 0.0 and np.array_equal(t, M)
    assert steered_target(M, E, agree_cos=0.7)[1] == 1.0  # orthogonal in x, y: corrected
    # the estimate barely moves in x, y: no agreement to read, so the correction applies
    still = np.array([0.05, 0.01, 0.0, 0.0, 0.0, 0.0])
    t, w = steered_target(M, still, agree_cos=0.7)
    assert w == 1.0 and np.allclose(t[:2], still[:2])
    assert steered_target(M, still, agree_cos=0.7, min_move=0.01)[1] == 0.0


def test_scores_rank_by_distance_and_point_at_the_target():
    target = np.array([0.2, -0.1, 0.0, 0.0, 0.0, 0.0])
    cands = np.array([[0.2, -0.1, 0.0, 0.0, 0.0, 0.0, 1.0],
                      [0.6, -0.1, 0.0, 0.0, 0.0, 0.0, 1.0],
                      [0.2, 0.5, 0.3, 0.0, 0.0, 0.0, -1.0]])
    r, d = target_scores(target, cands)
    np.testing.assert_allclose(r, [0.0, -0.4, -np.hypot(0.6, 0.3)])
    np.testing.assert_allclose(d[1], [-1, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(np.linalg.norm(d[1:], axis=1), 1.0)
    assert np.all(d[0] == 0)  # at the target: no direction, not NaN


def test_bad_input_is_refused():
    with pytest.raises(FloatingPointError):
        steered_target(M, np.full(6, np.nan))
    with pytest.raises(ValueError, match="6-D pose"):
        steered_target(M[:3], E)
    with pytest.raises(ValueError, match=r"\[K, 7\]"):
        target_scores(M, np.zeros(7))
