"""Algorithm 1 end to end with a PRM double: reward -||a - a*||, direction (a* - a)/||a* - a||."""

import math

import numpy as np
import pytest

from rover_drake.tts import (
    FALLBACK_BEST_FINITE,
    FALLBACK_FIRST_PROPOSAL,
    FALLBACK_HOLD,
    TtsConfig,
    rover_select,
)


class OracleScore:
    """Reward -||a - a*|| on the pose, direction the unit vector toward a*; counts calls and batch sizes."""

    def __init__(self, target):
        self.target = np.asarray(target, dtype=float)
        self.batches = []

    def __call__(self, actions):
        self.batches.append(len(actions))
        diff = self.target[None, :6] - actions[:, :6]
        n = np.linalg.norm(diff, axis=1)
        return -n, diff / np.maximum(n, 1e-12)[:, None]


def _episode(seed, mode, N=8, M=24):
    rng = np.random.default_rng(seed)
    target = np.append(rng.uniform(-0.5, 0.5, 6), 1.0)
    props = np.repeat(target[None], N, axis=0)
    props[:, :6] += rng.normal(0, 0.3, size=(N, 6))  # a noisy base policy
    oracle = OracleScore(target)
    res = rover_select(props, oracle, TtsConfig(num_proposals=N, num_expansions=M, mode=mode), rng)
    best_prop = np.min(np.linalg.norm(props[:, :6] - target[:6], axis=1))
    return np.linalg.norm(res.action[:6] - target[:6]), best_prop, res, oracle


def test_dg_beats_best_proposal_and_random_at_equal_budget():
    dg, rnd, best = [], [], []
    for seed in range(200):
        d, b, _, _ = _episode(seed, "dg")
        r, _, _, _ = _episode(seed, "random")
        dg.append(d)
        rnd.append(r)
        best.append(b)
    dg, rnd, best = map(np.asarray, (dg, rnd, best))
    assert dg.mean() < best.mean() and np.all(dg <= best + 1e-12)  # proposals are candidates too
    assert dg.mean() < rnd.mean()
    assert np.mean(dg < rnd) > 0.6


def test_all_candidates_scored_in_one_batched_call_and_argmax_executes():
    _, _, res, oracle = _episode(0, "dg")
    assert oracle.batches == [8, 32]  # directions at the N proposals, then all N + M at once
    assert res.candidates.shape == (32, 7) and res.score_calls == 2
    assert res.chosen == int(np.argmax(res.rewards))
    assert np.array_equal(res.action, res.candidates[res.chosen])
    _, _, res, oracle = _episode(0, "random")
    assert oracle.batches == [32]


def test_gripper_vote_applies_to_every_candidate():
    rng = np.random.default_rng(0)
    props = np.zeros((5, 7))
    props[:, 6] = [0.2, 0.6, 1.0, -1, -0.5]  # close wins 3:2; the value is the closers' mean
    res = rover_select(props, OracleScore(np.ones(7) * 0.2), TtsConfig(num_proposals=5, num_expansions=10), rng)
    assert np.allclose(res.candidates[:, 6], 0.6) and res.candidates.shape[0] == 15  # the same value everywhere
    assert res.action[6] == pytest.approx(0.6)


def test_n1_m0_returns_the_proposal_exactly():
    a = np.array([[0.123, -0.4, 0.9, 0.01, -0.02, 0.3, -0.7]])
    res = rover_select(a, OracleScore(np.zeros(7)), TtsConfig(num_proposals=1, num_expansions=0),
                       np.random.default_rng(0))
    assert np.array_equal(res.action, a[0])


def test_nan_proposals_are_dropped_and_nan_scores_fall_back():
    rng = np.random.default_rng(0)
    props = np.random.default_rng(1).uniform(-0.5, 0.5, (4, 7))
    props[0, 2] = np.nan
    res = rover_select(props, OracleScore(np.zeros(7)), TtsConfig(num_proposals=4, num_expansions=8), rng)
    assert res.nonfinite_proposals == 1 and np.all(np.isfinite(res.action)) and np.all(res.parents != 0)

    def nan_prm(actions):
        r = -np.linalg.norm(actions[:, :6], axis=1)
        r[::2] = np.nan
        return r, np.tile(np.eye(6)[0], (len(actions), 1))

    res = rover_select(props, nan_prm, TtsConfig(num_proposals=4, num_expansions=8), rng)
    assert res.fallback == FALLBACK_BEST_FINITE and np.isfinite(res.rewards[res.chosen])

    def all_nan(actions):
        return np.full(len(actions), np.nan), np.full((len(actions), 6), np.nan)

    res = rover_select(props, all_nan, TtsConfig(num_proposals=4, num_expansions=8), rng)
    voted = np.r_[props[1, :6], res.candidates[0, 6]]  # the first finite proposal, carrying the voted gripper
    assert res.fallback == FALLBACK_FIRST_PROPOSAL and np.array_equal(res.action, voted)
    assert res.bad_directions == 3

    res = rover_select(np.full((3, 7), np.inf), all_nan, TtsConfig(), rng, hold=np.r_[np.zeros(6), 1.0])
    assert res.fallback == FALLBACK_HOLD and res.action.tolist() == [0, 0, 0, 0, 0, 0, 1.0]


def test_bad_shapes_raise():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"\[N, 7\]"):
        rover_select(np.zeros((3, 6)), OracleScore(np.zeros(7)), TtsConfig(), rng)

    def wrong(actions):
        return np.zeros(len(actions) + 1), np.zeros((len(actions), 6))

    with pytest.raises(ValueError, match="rewards of shape"):
        rover_select(np.zeros((3, 7)), wrong, TtsConfig(num_proposals=3, num_expansions=3), rng)


def test_refinement_rounds_never_worsen_and_usually_help():
    gains = []
    for seed in range(50):
        rng = np.random.default_rng(seed)
        target = np.append(rng.uniform(-0.5, 0.5, 6), 1.0)
        props = target + np.r_[rng.normal(0, 0.3, 6), 0.0]
        props = props[None].repeat(4, 0) + np.c_[rng.normal(0, 0.3, (4, 6)), np.zeros(4)]
        base = rover_select(props, OracleScore(target), TtsConfig(num_proposals=4, num_expansions=8),
                            np.random.default_rng(seed))
        ref = rover_select(props, OracleScore(target), TtsConfig(num_proposals=4, num_expansions=8, refine_rounds=2),
                           np.random.default_rng(seed))
        d0 = np.linalg.norm(base.action[:6] - target[:6])
        d1 = np.linalg.norm(ref.action[:6] - target[:6])
        assert d1 <= d0 + 1e-12
        gains.append(d0 - d1)
    assert np.mean(gains) > 0


def test_config_validation():
    with pytest.raises(ValueError, match="mode"):
        TtsConfig(mode="beam")
    with pytest.raises(ValueError, match="num_proposals"):
        TtsConfig(num_proposals=0)
    with pytest.raises(ValueError, match="alpha"):
        TtsConfig(alpha=math.inf)


def _chunks():
    """Proposal 0: first step on the target, later steps far; proposal 1: first step off by 0.2, later steps on."""
    target = np.r_[0.3, -0.2, 0.1, 0.0, 0.0, 0.0, 1.0]
    chunks = np.repeat(target[None, None], 2, 0).repeat(4, 1)
    chunks[0, 1:, :3] -= 0.8
    chunks[1, 0, 0] += 0.2
    return target, chunks


def test_chunk_score_is_the_mean_reward_over_the_chunk_steps():
    target, chunks = _chunks()
    oracle = OracleScore(target)
    cfg = TtsConfig(num_proposals=2, num_expansions=0, chunk_score_steps=4)
    res = rover_select(chunks[:, 0], oracle, cfg, np.random.default_rng(0), later=chunks[:, 1:])
    assert oracle.batches == [2 + 2 * 3]
    expected = -np.linalg.norm(chunks[..., :6] - target[:6], axis=2).mean(axis=1)
    assert np.allclose(res.rewards, expected) and res.chosen_parent == 1
    first_only = rover_select(chunks[:, 0], oracle, TtsConfig(num_proposals=2, num_expansions=0),
                              np.random.default_rng(0), later=chunks[:, 1:])
    assert first_only.chosen_parent == 0
    # Shorter chunks than S: the steps there are; expansions inherit their parent's later steps.
    two = rover_select(chunks[:, 0], OracleScore(target), cfg, np.random.default_rng(0), later=chunks[:, 1:2])
    assert np.allclose(two.rewards, -np.linalg.norm(chunks[:, :2, :6] - target[:6], axis=2).mean(axis=1))
    dg = rover_select(chunks[:, 0], OracleScore(target), TtsConfig(num_proposals=2, num_expansions=6,
                      chunk_score_steps=4), np.random.default_rng(0), later=chunks[:, 1:])
    later_sum = -np.linalg.norm(chunks[:, 1:, :6] - target[:6], axis=2).sum(axis=1)
    own = -np.linalg.norm(dg.candidates[:, :6] - target[:6], axis=1)
    assert np.allclose(dg.rewards, (own + later_sum[dg.parents]) / 4)


def test_chunk_score_with_one_step_is_the_first_action_score_bitwise():
    target, chunks = _chunks()
    a = rover_select(chunks[:, 0], OracleScore(target), TtsConfig(num_proposals=2, num_expansions=6),
                     np.random.default_rng(3), later=chunks[:, 1:])
    b = rover_select(chunks[:, 0], OracleScore(target), TtsConfig(num_proposals=2, num_expansions=6),
                     np.random.default_rng(3))
    assert np.array_equal(a.candidates, b.candidates) and np.array_equal(a.rewards, b.rewards)


def test_chunk_score_a_nonfinite_later_step_rules_out_its_chunk():
    target, chunks = _chunks()
    chunks[1, 2, 3] = np.nan
    oracle = OracleScore(target)

    def finite_only(actions):  # a PRM that refuses NaN input, as RoVerPrm does
        assert np.all(np.isfinite(actions)), "a NaN step was sent to the PRM"
        return oracle(actions)

    res = rover_select(chunks[:, 0], finite_only, TtsConfig(num_proposals=2, num_expansions=0,
                       chunk_score_steps=4), np.random.default_rng(0), later=chunks[:, 1:])
    assert res.chosen_parent == 0 and res.fallback == FALLBACK_BEST_FINITE and np.all(np.isfinite(res.action))


def test_chunk_score_checks():
    target, chunks = _chunks()
    with pytest.raises(ValueError, match="chunk_score_steps"):
        TtsConfig(chunk_score_steps=0)
    with pytest.raises(ValueError, match="refine_rounds"):
        TtsConfig(chunk_score_steps=2, refine_rounds=1)
    with pytest.raises(ValueError, match=r"later must have shape \[N, L, 7\]"):
        rover_select(chunks[:, 0], OracleScore(target), TtsConfig(num_proposals=2, num_expansions=0,
                     chunk_score_steps=2), np.random.default_rng(0), later=chunks[:1, 1:])


def test_condition_gets_the_proposals_as_scored_once_before_any_score():
    rng = np.random.default_rng(0)
    target = np.append(rng.uniform(-0.5, 0.5, 6), 1.0)
    props = np.repeat(target[None], 5, axis=0)
    props[:, :6] += rng.normal(0, 0.3, size=(5, 6))
    props[1, 0] = 1.7  # clipped before it is scored
    props[3, 2] = np.nan  # dropped
    props[4, 6] = -1.0  # outvoted gripper
    oracle = OracleScore(target)
    seen = []

    def condition(p):
        assert oracle.batches == [], "condition must come before the first score call"
        seen.append(p.copy())

    res = rover_select(props, oracle, TtsConfig(num_proposals=5, num_expansions=8, mode="dg"), rng,
                       condition=condition)
    assert len(seen) == 1
    np.testing.assert_array_equal(seen[0], res.candidates[:4])
    assert seen[0][1, 0] == 1.0 and np.all(seen[0][:, 6] == 1.0) and np.isfinite(seen[0]).all()
    # nothing to score (N = 1, M = 0): no condition either
    seen.clear()
    rover_select(props[:1], oracle, TtsConfig(num_proposals=1, num_expansions=0), rng, condition=condition)
    assert seen == []
