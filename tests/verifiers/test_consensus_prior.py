"""ConsensusPrior: the PRM's reward minus a Gaussian penalty around the tick's proposals' mean pose."""

import math

import numpy as np
import pytest
import torch

from rover_drake.verifiers.consensus_prior import ConsensusPrior
from rover_drake.systems.values import HandleScorer, PrmHandle
from rover_drake.tts import TtsConfig, rover_select

TAU = 0.2


class _EstimatePrm:
    """An 'estimate'-form PRM with a fixed expert-pose estimate e: reward -|pose - e|^2 / (2 tau^2); directions
    point from the candidate to e. It keeps no proposals itself (no `condition`)."""

    def __init__(self, e):
        self.e = np.asarray(e, dtype=np.float64)
        self.estimate_log_tau = torch.tensor(math.log(TAU))
        self.calls = 0

    def pre_encode(self, obs):
        return self.e

    def score(self, cache, actions):
        self.calls += 1
        d = cache[None] - np.asarray(actions, dtype=np.float64)[:, :6]
        n = np.linalg.norm(d, axis=1, keepdims=True)
        return torch.as_tensor(-(d ** 2).sum(1) / (2 * TAU ** 2)), d / np.maximum(n, 1e-12)


def _conditioned(prm, weight, proposals):
    wrapped = ConsensusPrior(prm, weight)
    return wrapped, wrapped.condition(wrapped.pre_encode({}), proposals)


def test_the_prior_is_a_gaussian_around_the_proposals_mean_and_leaves_the_directions():
    rng = np.random.default_rng(0)
    e = rng.uniform(-0.5, 0.5, 6)
    props = np.concatenate([rng.uniform(-0.8, 0.8, (8, 6)), np.ones((8, 1))], axis=1)
    cands = np.concatenate([rng.uniform(-1, 1, (40, 6)), np.ones((40, 1))], axis=1)
    prm = _EstimatePrm(e)
    base_r, base_d = prm.score(e, cands)
    for w in (0.0, 0.5, 1.0, 4.0):
        wrapped, cache = _conditioned(prm, w, props)
        r, d = wrapped.score(cache, cands)
        m = props[:, :6].mean(0)
        tau = wrapped.tau  # the PRM's float32 scale
        np.testing.assert_allclose(r, base_r.numpy() - w * ((cands[:, :6] - m) ** 2).sum(1) / (2 * tau ** 2),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(d, base_d)  # the PRM's own directions
        # a product of two Gaussians: its argmax is the candidate nearest the precision-weighted centre
        centre = (e + w * m) / (1 + w)
        assert int(np.argmax(r)) == int(np.argmin(np.linalg.norm(cands[:, :6] - centre, axis=1)))
    assert ConsensusPrior(prm, 1.0).tau == pytest.approx(TAU)


def test_a_prm_without_a_learned_scale_uses_its_sigma_base_and_passes_its_attributes():
    class _Plain:
        class config:
            sigma_base = 0.1

        score_form = "as trained"

    wrapped = ConsensusPrior(_Plain(), 2.0)
    assert wrapped.tau == 0.1 and wrapped.score_form == "as trained" and wrapped.config.sigma_base == 0.1


def test_rover_select_conditions_the_prior_on_the_proposals_it_scores():
    """Through Algorithm 1 (DG mode): every score call sees the mean of the proposals as scored (gripper voted,
    clipped), and the chosen candidate maximises the PRM reward minus the prior."""
    rng = np.random.default_rng(3)
    props = np.concatenate([rng.uniform(-1.3, 1.3, (8, 6)), rng.uniform(-1, 1, (8, 1))], axis=1)  # some clip
    prm = _EstimatePrm(rng.uniform(-0.5, 0.5, 6))
    wrapped = ConsensusPrior(prm, 1.0)
    scorer = HandleScorer(PrmHandle(wrapped, wrapped.pre_encode({})))
    res = rover_select(props, scorer, TtsConfig(num_proposals=8, num_expansions=24, mode="dg"),
                       np.random.default_rng(0), condition=scorer.condition)
    m = np.clip(props[:, :6], -1, 1).mean(0)  # the scored proposals are the clipped ones
    np.testing.assert_allclose(scorer.handle.cache[1], m, atol=1e-6)
    expect = prm.score(prm.e, res.candidates)[0].numpy() - ((res.candidates[:, :6] - m) ** 2).sum(1) / (2 * TAU ** 2)
    np.testing.assert_allclose(res.rewards, expect, atol=1e-5)
    assert res.chosen == int(np.argmax(expect)) and prm.calls >= 2


def test_bad_weights_proposals_and_an_unconditioned_cache_are_refused():
    prm = _EstimatePrm(np.zeros(6))
    for w in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="weight"):
            ConsensusPrior(prm, w)
    wrapped = ConsensusPrior(prm, 1.0)
    with pytest.raises(ValueError, match="condition"):
        wrapped.score(wrapped.pre_encode({}), np.zeros((3, 7)))
    for bad in (np.zeros((0, 7)), np.full((2, 7), np.nan), np.zeros(7)):
        with pytest.raises(ValueError, match="proposals"):
            wrapped.condition(wrapped.pre_encode({}), bad)


def test_the_loop_settings_wrap_the_prm_and_check_the_weight():
    from rover_drake.rollout.settings import LoopSettings

    with pytest.raises(ValueError, match="consensus_prior"):
        LoopSettings(policy="scripted", consensus_prior=-0.5)
    with pytest.raises(ValueError, match="consensus_prior"):
        LoopSettings(policy="scripted", consensus_prior=True)
    with pytest.raises(ValueError, match="neither a weight nor an existing prior file"):
        LoopSettings(policy="scripted", consensus_prior="no/such/prior.json")


def test_a_weight_per_pose_dimension_blends_each_dimension_on_its_own():
    """Per-dimension weights: the argmax is the candidate nearest the per-dimension centre (e + w m) / (1 + w);
    the same weight in all six dimensions is the scalar prior."""
    rng = np.random.default_rng(5)
    e = rng.uniform(-0.5, 0.5, 6)
    props = np.concatenate([rng.uniform(-0.8, 0.8, (8, 6)), np.ones((8, 1))], axis=1)
    m = props[:, :6].mean(0)
    cands = np.concatenate([rng.uniform(-1, 1, (400, 6)), np.ones((400, 1))], axis=1)
    prm = _EstimatePrm(e)
    w = np.array([0.0, 9.0, 1.0, 1000.0, 0.25, 4.0])
    wrapped, cache = _conditioned(prm, w, props)
    r, _ = wrapped.score(cache, cands)
    centre = (e + w * m) / (1 + w)
    # -|a - e|^2 - sum w_d (a_d - m_d)^2 = -sum (1 + w_d) (a_d - c_d)^2 + const: nearest in that metric
    assert int(np.argmax(r)) == int(np.argmin((((cands[:, :6] - centre) ** 2) * (1 + w)).sum(1)))
    same, c2 = _conditioned(prm, np.full(6, 2.0), props)
    scalar, c3 = _conditioned(prm, 2.0, props)
    np.testing.assert_allclose(same.score(c2, cands)[0], scalar.score(c3, cands)[0], rtol=1e-12)
    for bad in ([1.0] * 5, [1.0, -1, 1, 1, 1, 1], [np.nan] * 6, "x"):
        with pytest.raises(ValueError, match="one per pose dimension"):
            ConsensusPrior(prm, bad)


def test_fitted_weights_are_the_inverse_variance_blend_of_two_independent_estimates():
    """a the expert, m = a + noise of variance s_m^2, e = a + noise of s_e^2: the best blend gives e the share
    s_m^2 / (s_m^2 + s_e^2), i.e. the prior weight s_e^2 / s_m^2; a perfect e gets weight 0."""
    from rover_drake.verifiers.consensus_prior import MAX_PRIOR_WEIGHT, fit_prior_weights

    rng = np.random.default_rng(0)
    n = 200_000
    a = rng.uniform(-1, 1, (n, 6))
    s_m = np.array([0.1, 0.1, 0.2, 0.05, 0.1, 0.3])
    s_e = np.array([0.3, 0.1, 0.1, 0.0, 100.0, 0.3])
    m = a + rng.normal(size=(n, 6)) * s_m
    e = a + rng.normal(size=(n, 6)) * s_e
    fit = fit_prior_weights(e, m, a)
    blend = s_m ** 2 / (s_m ** 2 + s_e ** 2)
    np.testing.assert_allclose(fit["blend"], blend, atol=0.01)
    np.testing.assert_allclose(fit["weights"][:3], (s_e ** 2 / s_m ** 2)[:3], rtol=0.05)
    assert fit["weights"][3] == pytest.approx(0.0, abs=1e-9)  # e is the expert in drx
    assert fit["weights"][4] == MAX_PRIOR_WEIGHT  # e is noise in dry: the prior takes over, capped
    np.testing.assert_allclose(fit["rms_mean"], s_m, rtol=0.02)
    for bad in ((e[:, :5], m[:, :5], a[:, :5]), (e[:1], m[:1], a[:1]), (e, m[:10], a)):
        with pytest.raises(ValueError, match="arrays of one shape"):
            fit_prior_weights(*bad)
    with pytest.raises(ValueError, match="finite"):
        fit_prior_weights(np.full((3, 6), np.nan), m[:3], a[:3])


def test_a_prior_file_round_trips_per_task_and_bad_files_say_what_is_expected(tmp_path):
    from rover_drake.verifiers.consensus_prior import (check_prior_spec, read_prior_file, resolve_prior,
                                                 write_prior_file)

    w = {"pick_place": [1, 2, 3, 4, 5, 6], "stack_bowls": [0.5] * 6}
    path = write_prior_file(tmp_path / "p" / "prior.json", w, seeds=[1, 2])
    np.testing.assert_array_equal(read_prior_file(path, "stack_bowls"), [0.5] * 6)
    np.testing.assert_array_equal(resolve_prior(str(path), "pick_place"), [1, 2, 3, 4, 5, 6])
    assert resolve_prior(2.0, "pick_place") == 2.0 and check_prior_spec(path) == str(path)
    with pytest.raises(ValueError, match="no weights for task 'push_button'"):
        read_prior_file(path, "push_button")
    with pytest.raises(ValueError, match="the weights of x"):
        write_prior_file(tmp_path / "bad.json", {"x": [1.0, 2.0]})
    (tmp_path / "other.json").write_text('{"weights": {}}')
    with pytest.raises(ValueError, match="not a consensus prior file"):
        read_prior_file(tmp_path / "other.json", "pick_place")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ValueError, match="not JSON"):
        read_prior_file(tmp_path / "broken.json", "pick_place")
    with pytest.raises(FileNotFoundError, match="fit-consensus-prior"):
        read_prior_file(tmp_path / "missing.json", "pick_place")
