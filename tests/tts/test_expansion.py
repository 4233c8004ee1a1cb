"""Pure-math tests of Algorithm 1's expansion step: the cone, magnitudes, the M split, Gaussian mode."""

import math

import numpy as np
import pytest

from rover_drake.tts import cone_sample, expand_proposals, gaussian_sample, split_budget


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("alpha_deg", [5.0, 30.0, 90.0])
def test_every_cone_sample_lies_within_alpha_of_u(seed, alpha_deg):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(6)
    alpha = math.radians(alpha_deg)
    eps = cone_sample(u, 200, alpha, 0.1, rng)
    u_hat = u / np.linalg.norm(u)
    cos = eps @ u_hat / np.linalg.norm(eps, axis=1)
    angles = np.arccos(np.clip(cos, -1, 1))
    assert eps.shape == (200, 6)
    assert np.all(angles <= alpha + 1e-9)
    # theta ~ U(0, alpha): the angles spread over the whole cone, not just its axis.
    assert angles.max() > 0.8 * alpha and angles.min() < 0.2 * alpha


def test_cone_magnitudes_are_half_normal_with_sigma():
    rng = np.random.default_rng(0)
    eps = cone_sample(np.eye(6)[2], 20000, math.radians(30), 0.1, rng)
    m = np.linalg.norm(eps, axis=1)
    # E|N(0, s^2)| = s sqrt(2/pi); E m^2 = s^2.
    assert abs(m.mean() - 0.1 * math.sqrt(2 / math.pi)) < 0.002
    assert abs(np.mean(m**2) - 0.01) < 0.0005


def test_cone_angles_are_uniform_in_zero_alpha():
    rng = np.random.default_rng(1)
    u = np.ones(6)
    alpha = math.radians(40)
    eps = cone_sample(u, 20000, alpha, 0.2, rng)
    ang = np.arccos(np.clip(eps @ (u / np.linalg.norm(u)) / np.linalg.norm(eps, axis=1), -1, 1))
    assert abs(ang.mean() - alpha / 2) < 0.01
    hist, _ = np.histogram(ang, bins=4, range=(0, alpha))
    assert hist.min() > 0.9 * hist.max()


def test_cone_rejects_bad_direction():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="direction"):
        cone_sample(np.zeros(6), 3, 0.5, 0.1, rng)
    with pytest.raises(ValueError, match="shape"):
        cone_sample(np.ones(7), 3, 0.5, 0.1, rng)


def test_gaussian_sample_statistics():
    eps = gaussian_sample(50000, 0.1, np.random.default_rng(0))
    assert eps.shape == (50000, 6)
    assert np.allclose(eps.std(axis=0), 0.1, atol=0.002)
    assert np.allclose(eps.mean(axis=0), 0.0, atol=0.002)


@pytest.mark.parametrize("M,N,expected", [(24, 8, [3] * 8), (10, 4, [3, 3, 2, 2]), (3, 8, [1, 1, 1, 0, 0, 0, 0, 0]),
                                          (0, 3, [0, 0, 0])])
def test_split_budget(M, N, expected):
    counts = split_budget(M, N)
    assert counts.tolist() == expected
    assert counts.sum() == M


def test_expansion_noises_pose_only_and_keeps_parents():
    rng = np.random.default_rng(3)
    props = rng.uniform(-0.5, 0.5, size=(4, 7))
    dirs = rng.standard_normal((4, 6))
    for mode in ("dg", "random"):
        exp, parents, bad = expand_proposals(props, split_budget(10, 4), rng, mode=mode, sigma=0.1, alpha=0.5,
                                             directions=dirs)
        assert exp.shape == (10, 7) and bad == 0
        assert parents.tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 3, 3]
        assert np.array_equal(exp[:, 6], props[parents, 6])  # gripper untouched
        assert np.all(np.abs(exp[:, :6] - props[parents, :6]).sum(axis=1) > 0)


def test_dg_expansion_points_along_direction():
    rng = np.random.default_rng(4)
    # Non-zero proposals: the candidate minus its parent must lie in the cone ("add epsilon", not "replace by it").
    props = np.array([[0.3, -0.2, 0.1, 0.05, 0.0, -0.1, 1.0], [-0.4, 0.2, 0.3, 0.0, 0.1, 0.2, -1.0]])
    dirs = np.array([[1.0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, -1.0]])
    exp, parents, _ = expand_proposals(props, np.array([50, 50]), rng, mode="dg", sigma=0.1, alpha=0.3,
                                       directions=dirs, clip=False)
    eps = exp[:, :6] - props[parents, :6]
    d = eps / np.linalg.norm(eps, axis=1, keepdims=True)
    assert np.all(np.sum(d * dirs[parents], axis=1) >= math.cos(0.3) - 1e-9)
    assert np.array_equal(exp[:, 6], props[parents, 6])  # the gripper is copied, never noised
    assert np.all(np.linalg.norm(eps, axis=1) < 0.6)  # steps of about sigma, not the proposal's size


def test_dg_without_usable_direction_falls_back_to_gaussian():
    rng = np.random.default_rng(5)
    props = np.zeros((2, 7))
    dirs = np.array([[np.nan] * 6, [1.0, 0, 0, 0, 0, 0]])
    exp, _, bad = expand_proposals(props, np.array([3, 3]), rng, mode="dg", sigma=0.1, alpha=0.3, directions=dirs)
    assert bad == 1 and np.all(np.isfinite(exp))
    with pytest.raises(ValueError, match="directions"):
        expand_proposals(props, np.array([3, 3]), rng, mode="dg", sigma=0.1, alpha=0.3, directions=None)


def test_expansion_clips_pose_to_unit_box():
    rng = np.random.default_rng(6)
    props = np.full((1, 7), 0.99)
    exp, _, _ = expand_proposals(props, np.array([100]), rng, mode="random", sigma=0.5)
    assert exp[:, :6].max() <= 1.0 and exp[:, :6].min() >= -1.0
