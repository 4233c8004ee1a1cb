"""Fuzzing Algorithm 1: whatever the proposals, rewards and directions (NaN, inf, huge, zero), the executed action
is finite and in [-1, 1], and malformed shapes raise a clear ValueError."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rover_drake.tts import TtsConfig, rover_select

WILD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -0.0, 1.0, -1.0, 1.1, -1.1, 1e30, -1e30, 1e-300, np.nan, np.inf, -np.inf]),
)


def wild_rows(n):
    return st.lists(st.lists(WILD, min_size=7, max_size=7), min_size=n, max_size=n)


@st.composite
def cases(draw):
    n = draw(st.integers(1, 6))
    m = draw(st.integers(0, 12))
    mode = draw(st.sampled_from(["dg", "random"]))
    proposals = np.array(draw(wild_rows(n)), dtype=np.float64)
    config = TtsConfig(num_proposals=n, num_expansions=m, mode=mode, alpha=draw(st.floats(0, math.pi)),
                       expansion_sigma=draw(st.sampled_from([0.0, 0.1, 1.0, 1e6])),
                       refine_rounds=(rounds := draw(st.integers(0, 2))), clip=draw(st.booleans()),
                       chunk_score_steps=1 if rounds else draw(st.integers(1, 3)))
    reward_kind = draw(st.sampled_from(["wild", "finite", "nan", "constant"]))
    dir_kind = draw(st.sampled_from(["wild", "unit", "zero", "nan", "huge"]))
    later = None  # the chunks' later steps, wild too (chunk scoring reads them)
    if draw(st.booleans()):
        steps = draw(st.integers(1, 2))
        later = np.array(draw(st.lists(wild_rows(steps), min_size=n, max_size=n)), dtype=np.float64)
    return proposals, config, reward_kind, dir_kind, draw(st.integers(0, 2**31)), later


def make_score(kind, dir_kind, seed):
    rng = np.random.default_rng(seed)

    def score(actions):
        k = len(actions)
        if kind == "wild":
            r = rng.choice([np.nan, np.inf, -np.inf, 1e308, -1e308, 0.0, 1.0], size=k)
        elif kind == "finite":
            r = rng.normal(size=k)
        elif kind == "nan":
            r = np.full(k, np.nan)
        else:
            r = np.zeros(k)
        if dir_kind == "unit":
            d = rng.normal(size=(k, 6))
            d /= np.linalg.norm(d, axis=1, keepdims=True)
        elif dir_kind == "zero":
            d = np.zeros((k, 6))
        elif dir_kind == "nan":
            d = np.full((k, 6), np.nan)
        elif dir_kind == "huge":
            d = rng.normal(size=(k, 6)) * 1e300
        else:
            d = rng.choice([np.nan, np.inf, 0.0, 1.0, -1e300], size=(k, 6))
        return r, d

    return score


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_the_executed_action_is_always_finite_and_in_range(case):
    proposals, config, reward_kind, dir_kind, seed, later = case
    with np.errstate(all="ignore"):
        res = rover_select(proposals, make_score(reward_kind, dir_kind, seed), config,
                           np.random.default_rng(seed), later=later)
    a = res.action
    assert a.shape == (7,) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0), (a, res.fallback)
    if np.any(np.all(np.isfinite(proposals), axis=1)):
        assert res.chosen >= 0 and res.chosen_parent >= 0
        if config.clip:  # the scored action is the executed one
            np.testing.assert_array_equal(a, res.candidates[res.chosen])
    else:
        assert res.fallback == "hold"


def test_best_of_n_in_the_default_mode_runs():
    """M = 0 is Best-of-N: no directions are asked for, no expansion is drawn, the best proposal runs."""
    props = np.array([[0.1] * 6 + [1.0], [0.5] * 6 + [1.0], [-0.2] * 6 + [1.0]])
    calls = []

    def score(actions):
        calls.append(len(actions))
        return -np.abs(actions[:, 0] - 0.5), np.ones((len(actions), 6)) / np.sqrt(6)

    res = rover_select(props, score, TtsConfig(num_proposals=3, num_expansions=0, mode="dg"),
                       np.random.default_rng(0))
    assert calls == [3] and res.chosen == 1 and np.array_equal(res.action, props[1])


def test_out_of_range_proposals_are_clipped_before_scoring():
    props = np.array([[1e30, -3.0, 0.2, 0.0, 0.0, 0.0, -1.1]])
    seen = []

    def score(actions):
        seen.append(actions.copy())
        return np.zeros(len(actions)), np.ones((len(actions), 6)) / np.sqrt(6)

    res = rover_select(props, score, TtsConfig(num_proposals=1, num_expansions=4), np.random.default_rng(0))
    assert np.all(np.abs(np.concatenate(seen)) <= 1.0)
    np.testing.assert_array_equal(res.candidates[0], [1.0, -1.0, 0.2, 0.0, 0.0, 0.0, -1.0])
    assert res.clipped >= 1


@pytest.mark.parametrize("bad", [np.zeros((0, 7)), np.zeros((3, 6)), np.zeros(7), np.zeros((2, 7, 1))])
def test_malformed_proposals_raise_a_clear_error(bad):
    with pytest.raises(ValueError, match=r"proposals must have shape \[N, 7\]"):
        rover_select(bad, None, TtsConfig(num_proposals=1, num_expansions=0), np.random.default_rng(0))


@pytest.mark.parametrize("ret", [(np.zeros(0), np.zeros((0, 6))), (np.zeros(5), np.zeros((5, 5)))])
def test_a_score_function_of_the_wrong_shape_raises_a_clear_error(ret):
    with pytest.raises(ValueError, match="PRM score must return"):
        rover_select(np.zeros((2, 7)), lambda a: ret, TtsConfig(num_proposals=2, num_expansions=2),
                     np.random.default_rng(0))


class _FuzzPrm:
    """A PRM whose scores are whatever the case says (through make_score)."""

    def __init__(self, score):
        self._score = score

    def pre_encode(self, obs):
        return None

    def score(self, cache, actions):
        return self._score(np.asarray(actions))


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases(), st.integers(1, 3), st.sampled_from(["world", "local"]))
def test_the_selector_system_never_outputs_a_bad_action(case, chunk, frame):
    """The same fuzzing through RoVerSelector (the Drake system), chunks and local frames included."""
    from rover_drake.systems import RoVerSelector
    from rover_drake.systems.values import PrmHandle, Proposals

    proposals, config, reward_kind, dir_kind, seed, later = case
    sel = RoVerSelector(config)
    ctx = sel.CreateDefaultContext()
    actions = np.repeat(proposals[:, None, :], chunk, axis=1)
    if later is not None and chunk > 1:
        actions[:, 1:] = later[:, :1] if later.shape[1] < chunk - 1 else later[:, : chunk - 1]
    sel.GetInputPort("proposals").FixValue(ctx, Proposals(actions=actions, frame=frame, chunk_length=chunk))
    sel.GetInputPort("prm").FixValue(ctx, PrmHandle(prm=_FuzzPrm(make_score(reward_kind, dir_kind, seed))))
    sel.GetInputPort("state").FixValue(ctx, np.array([0.5, 0.0, 0.3, 0.3, -0.2, 1.0, 1.0, 0.0]))
    with np.errstate(all="ignore"):
        a = np.asarray(sel.GetOutputPort("action").Eval(ctx))
        diag = sel.GetOutputPort("diagnostics").Eval(ctx)
        assert a.shape == (7,) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0), (a, diag.fallback)
        if chunk > 1:  # the chosen chunk's next step, converted with the pose at its own tick
            from pydrake.systems.analysis import Simulator

            sim = Simulator(sel, ctx)
            sim.AdvanceTo(0.1)
            a = np.asarray(sel.GetOutputPort("action").Eval(ctx))
            assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0), a
