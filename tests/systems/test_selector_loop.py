"""RoVer systems in a closed loop around a fake station: timing, caching, determinism, NaN safety, chunks, frames."""

import numpy as np
import pytest
from systems_doubles import OraclePrm, TargetPolicy, build, simulate

from rover_drake.interfaces import rpy_to_matrix
from rover_drake.tts import local_to_world


def _in_range(action):
    """What the selector executes for a lone proposal: its pose clipped to [-1, 1] (the station's range)."""
    return np.clip(action, -1.0, 1.0)


def _diag(sim, sel):
    return sel.GetOutputPort("diagnostics").Eval(sel.GetMyContextFromRoot(sim.get_context()))


@pytest.fixture(scope="module")
def rover_run():
    pol = TargetPolicy()
    prm = OraclePrm(pol)
    d, st, _, _, sel = build(pol, prm, N=8, M=24)
    sim = simulate(d, 0.95)
    return pol, prm, st, sel, sim


def test_one_selection_per_tick_and_no_one_tick_lag(rover_run):
    pol, prm, st, sel, sim = rover_run
    ticks = [round(t, 6) for t, _ in st.log]
    assert ticks == [round(0.1 * k, 6) for k in range(10)]
    # The policy ran once per tick, at the tick's own time: the action executed from t_k came from obs(t_k).
    assert [round(t, 6) for t, _, _ in pol.calls] == ticks


def test_perception_cache_is_computed_once_per_tick(rover_run):
    pol, prm, st, sel, sim = rover_run
    assert prm.pre_encode_calls == 10
    # Per tick: the directions at the N proposals, then all N + M candidates in one batched call.
    assert prm.score_batches == [8, 32] * 10
    assert st.render_calls == 2 * 10  # each camera rendered once per tick, shared by policy and PRM


def test_once_per_tick_when_other_events_land_ulps_before_the_tick():
    pol = TargetPolicy()
    prm = OraclePrm(pol)
    d, st, _, _, sel = build(pol, prm, N=4, M=8, inner_period=0.01)  # 30 * 0.01 < 3 * 0.1 in floating point
    simulate(d, 0.95)
    assert prm.pre_encode_calls == len(pol.calls) == len(st.log) == 10
    # Every inner step inside tick k (from its first step at ~k * dt on) executed tick k's selection.
    for t, a in st.inner_log:
        k = int(np.floor(t / 0.1 + 1e-6))
        assert np.array_equal(a, st.log[k][1]), t


def test_selected_action_is_argmax_and_held_between_ticks(rover_run):
    pol, prm, st, sel, sim = rover_run
    # Every selection tick executes the candidate nearest the expert action at that tick's observation (the
    # oracle's score, recomputed here from the candidates it was given, not from what the selector reports).
    assert len(st.log) == len(pol.calls) == 10 and len(prm.scored) == 20
    for k, ((_, executed), (_, _, expert)) in enumerate(zip(st.log, pol.calls)):
        cands = prm.scored[2 * k + 1]  # the tick's second call: all N + M candidates at once
        assert cands.shape == (32, 7), k
        known = -np.linalg.norm(expert[None, :6] - cands[:, :6], axis=1)
        # the PRM input sees the candidates in fp32: the executed one is the nearest to a few ulps, and only it
        gap = np.abs(cands - executed[None]).max(axis=1)
        assert int(np.argmin(gap)) == int(np.argmax(known)) and gap.min() < 1e-6 < np.partition(gap, 1)[1], k
    diag = _diag(sim, sel)
    assert diag.tick == 9 and diag.source == "select"
    assert diag.candidates.shape == (32, 7) and diag.rewards.shape == (32,)
    np.testing.assert_allclose(diag.candidates, prm.scored[-1], rtol=0, atol=1e-6)
    np.testing.assert_allclose(diag.rewards, -np.linalg.norm(pol.calls[-1][2][None, :6] - prm.scored[-1][:, :6],
                                                             axis=1), rtol=0, atol=1e-6)
    assert diag.chosen == int(np.argmax(diag.rewards))
    assert np.array_equal(diag.action, diag.candidates[diag.chosen])
    assert np.array_equal(st.log[-1][1], diag.action)
    # Between ticks (t = 0.95) the output is the held action and asks the policy nothing.
    ctx = sel.GetMyContextFromRoot(sim.get_context())
    n_calls = len(pol.calls)
    assert np.array_equal(sel.GetOutputPort("action").Eval(ctx), diag.action)
    assert len(pol.calls) == n_calls
    assert set(diag.timings_ms) >= {"render", "policy", "pre_encode", "expand", "score", "total"}


def _action_errors(st, pol):
    """Per tick: distance of the executed pose action to the expert's at that tick's observation."""
    return [np.linalg.norm(a[:6] - expert[:6]) for (_, a), (_, _, expert) in zip(st.log, pol.calls)]


def test_rover_beats_base_policy_in_closed_loop():
    errs = {"base": [], "rover": []}
    for seed in range(3):
        for name, (N, M) in {"base": (1, 0), "rover": (8, 24)}.items():
            pol = TargetPolicy(sigma=0.5)
            d, st, _, _, _ = build(pol, OraclePrm(pol), N=N, M=M, seed=seed)
            simulate(d, 0.55)
            errs[name] += _action_errors(st, pol)
    assert np.mean(errs["rover"]) < 0.6 * np.mean(errs["base"])


def test_n1_m0_reproduces_the_base_policy_exactly_and_never_encodes():
    pol = TargetPolicy()
    prm = OraclePrm(pol)
    d, st, _, _, _ = build(pol, prm, N=1, M=0, seed=3)
    simulate(d, 0.55)
    assert len(st.log) == len(pol.calls) == 6
    for (_, executed), (_, props, _) in zip(st.log, pol.calls):
        assert np.array_equal(executed, _in_range(props[0]))
    assert prm.pre_encode_calls == 0  # Best-of-1 has nothing to score


def test_n1_m0_without_prm_connected():
    pol = TargetPolicy()
    d, st, _, _, _ = build(pol, None, N=1, M=0)
    simulate(d, 0.25)
    assert [np.array_equal(a, _in_range(p[0])) for (_, a), (_, p, _) in zip(st.log, pol.calls)] == [True] * 3


def test_unconnected_prm_with_rover_is_a_clear_error():
    pol = TargetPolicy()
    d, *_ = build(pol, None, N=4, M=4)
    with pytest.raises(Exception, match="prm` input is not connected"):
        simulate(d, 0.05)


def _run(seed, N=4, M=8, mode="dg"):
    pol = TargetPolicy()
    d, st, _, _, _ = build(pol, OraclePrm(pol), N=N, M=M, seed=seed, mode=mode)
    simulate(d, 0.45)
    return np.array([a for _, a in st.log])


def test_determinism_with_seeds():
    a, b, c = _run(7), _run(7), _run(8)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_nan_policy_and_nan_prm_never_reach_the_robot():
    # Half the proposals NaN: dropped and counted; the rest still compete.
    pol = TargetPolicy(nan_rows=4)
    d, st, _, _, sel = build(pol, OraclePrm(pol), N=8, M=8)
    sim = simulate(d, 0.35)
    diag = _diag(sim, sel)
    assert diag.counters["nonfinite_proposals"] == 4 * 4
    assert np.all(diag.parents >= 4)
    # Every proposal NaN: the robot holds its pose.
    pol = TargetPolicy(nan_rows=8)
    d, st, _, _, sel = build(pol, OraclePrm(pol), N=8, M=8)
    sim = simulate(d, 0.35)
    assert _diag(sim, sel).counters["hold"] == 4
    assert all(np.array_equal(a[:6], np.zeros(6)) for _, a in st.log)
    # A PRM that scores NaN: the first finite proposal executes, counted.
    pol = TargetPolicy()
    d, st, _, _, sel = build(pol, OraclePrm(pol, nan_scores=True), N=8, M=8)
    sim = simulate(d, 0.35)
    assert _diag(sim, sel).counters["first_finite_proposal"] == 4
    for (_, a), (_, props, _) in zip(st.log, pol.calls):
        assert np.array_equal(a[:6], _in_range(props[0])[:6])
    # A PRM that refuses NaN scores with FloatingPointError (as RoVerPrm does): the same fallback, counted.
    pol = TargetPolicy()
    d, st, _, _, sel = build(pol, OraclePrm(pol, nan_scores=True, refuse_nan=True), N=8, M=8)
    sim = simulate(d, 0.35)
    counts = _diag(sim, sel).counters
    assert counts["first_finite_proposal"] == 4 and counts["prm_refused"] == 8  # two score calls per tick
    for (_, a), (_, props, _) in zip(st.log, pol.calls):
        assert np.array_equal(a[:6], _in_range(props[0])[:6])
    # (FakeStation asserts on every tick that the action it reads is finite.)


def test_wrong_shaped_proposals_give_a_clear_error():
    pol = TargetPolicy(shape=(8, 6))
    d, *_ = build(pol, OraclePrm(pol), N=8, M=8)
    with pytest.raises(ValueError, match=r"expected \[8, 7\]"):
        simulate(d, 0.05)


def test_chunked_policy_executes_the_chosen_chunk():
    pol = TargetPolicy(chunk_length=3)
    prm = OraclePrm(pol)
    d, st, _, _, sel = build(pol, prm, N=4, M=8)
    sim = simulate(d, 0.55)
    # The policy and PRM are queried at ticks 0 and 3 only; ticks 1, 2, 4, 5 execute the chosen chunk's steps.
    assert [round(t, 6) for t, _, _ in pol.calls] == [0.0, 0.3]
    assert prm.pre_encode_calls == 2
    diag = _diag(sim, sel)
    chunk = pol.calls[1][1][diag.chosen_parent]
    assert diag.source == "chunk"
    assert np.array_equal(st.log[4][1], _in_range(chunk[1])) and np.array_equal(st.log[5][1], _in_range(chunk[2]))


class TwoChunkPolicy(TargetPolicy):
    """Chunk 0 starts exactly at the expert's action and then leaves it; chunk 1 starts a little off and stays on."""

    def predict_action(self, obs, n, rng):
        a = np.repeat(self.expert(obs)[None, None], n, 0).repeat(3, 1)
        a[0, 1:, :3] = -a[0, 1:, :3]
        a[1:, 0, :3] += 0.1
        self.calls.append((obs["time"], a.copy(), self.expert(obs)))
        return a


@pytest.mark.parametrize("steps, parent", [(1, 0), (3, 1)])
def test_chunk_scoring_judges_each_proposal_by_its_chunk_steps(steps, parent):
    pol = TwoChunkPolicy(chunk_length=3)
    prm = OraclePrm(pol)
    d, st, _, _, sel = build(pol, prm, N=2, M=0, chunk_score_steps=steps)
    sim = simulate(d, 0.25)
    assert prm.score_batches == [2 + 2 * (steps - 1)]  # the first actions and each chunk's later steps, one call
    assert _diag(sim, sel).chosen_parent == parent
    chunk = pol.calls[0][1][parent]
    assert np.array_equal(st.log[1][1], _in_range(chunk[1])) and np.array_equal(st.log[2][1], _in_range(chunk[2]))


def test_chunked_policy_reselects_every_step_when_asked():
    pol = TargetPolicy(chunk_length=3)
    d, st, _, _, _ = build(pol, OraclePrm(pol), N=4, M=8, reselect_every_step=True)
    simulate(d, 0.55)
    assert len(pol.calls) == 6


class LocalTargetPolicy(TargetPolicy):
    """Emits end-effector-frame deltas; `calls` logs the world-frame actions they stand for."""

    frame = "local"

    def predict_action(self, obs, n, rng):
        world = super().predict_action(obs, n, rng)
        R = rpy_to_matrix(obs["state"][3:6])
        return local_to_world(world, R.T)  # = world_to_local


def test_local_frame_proposals_are_converted_to_world():
    rpy = (0.4, -0.3, 1.2)
    pol = LocalTargetPolicy()
    d, st, _, _, _ = build(pol, None, N=1, M=0, rpy=rpy)
    simulate(d, 0.25)
    for (_, a), (_, world, _) in zip(st.log, pol.calls):
        assert np.allclose(a, _in_range(world[0]), atol=1e-6)
        assert not np.allclose(a[:3], local_to_world(world[0], rpy_to_matrix(rpy).T)[:3])  # it was rotated
    # With RoVer the world-frame expansion still finds the world-frame expert.
    pol = LocalTargetPolicy()
    d, st, _, _, _ = build(pol, OraclePrm(pol), N=8, M=24, rpy=rpy)
    simulate(d, 0.25)
    base = [np.linalg.norm(p[:, :6] - e[:6], axis=1).min() for _, p, e in pol.calls]
    assert np.mean(_action_errors(st, pol)) < np.mean(base)


def test_systems_reject_bad_arguments_clearly():
    from rover_drake.systems import PolicySystem, PrmSystem, RoVerSelector

    with pytest.raises(ValueError, match="not a base policy"):
        PolicySystem(object())
    with pytest.raises(ValueError, match="num_proposals"):
        PolicySystem(TargetPolicy(), num_proposals=0)
    with pytest.raises(ValueError, match=r"not a verifier: it needs pre_encode\(\)"):
        PrmSystem(object())
    with pytest.raises(ValueError, match="TtsConfig"):
        RoVerSelector(config={"N": 8})
    with pytest.raises(ValueError, match="control_period"):
        RoVerSelector(control_period=0.0)
    with pytest.raises(ValueError, match="seed"):
        RoVerSelector(seed=-1)


def test_selector_refuses_a_policy_system_with_another_n():
    """N has one source, the TtsConfig: a PolicySystem drawing another number is an error, not a silent mix."""
    d, _, _, _, sel = build(TargetPolicy(), None, N=4, M=0, mode="random", selector_n=8)
    with pytest.raises(ValueError, match="4 proposals arrived but TtsConfig.num_proposals is 8"):
        sel.GetOutputPort("action").Eval(sel.GetMyContextFromRoot(d.CreateDefaultContext()))


def test_a_prm_that_refuses_to_encode_falls_back_to_the_first_proposal():
    class RefusingPrm(OraclePrm):
        def pre_encode(self, obs):
            self.pre_encode_calls += 1
            raise FloatingPointError("non-finite features")

    pol = TargetPolicy()
    d, st, _, _, sel = build(pol, RefusingPrm(pol), N=4, M=4)
    sim = simulate(d, 0.25)
    assert _diag(sim, sel).counters["first_finite_proposal"] == 3
    for (_, a), (_, props, _) in zip(st.log, pol.calls):
        assert np.array_equal(a[:6], _in_range(props[0])[:6])


class _ContextPrm(OraclePrm):
    """A PRM that conditions on the tick's proposals, as RoVerPrm with proposal context: it scores only a
    conditioned cache, and condition() returns a new one."""

    def __init__(self, policy):
        super().__init__(policy)
        self.conditioned_on = []

    def condition(self, cache, proposals):
        self.conditioned_on.append(np.array(proposals))
        return {**cache, "proposals": np.array(proposals)}

    def score(self, cache, actions):
        assert "proposals" in cache, "scored an unconditioned cache"
        return super().score(cache, actions)


def test_a_prm_that_conditions_on_the_proposals_gets_each_ticks_proposals_as_scored():
    pol = TargetPolicy()
    prm = _ContextPrm(pol)
    d, st, _, prm_sys, sel = build(pol, prm, N=8, M=24)
    sim = simulate(d, 0.95)
    assert len(prm.conditioned_on) == prm.pre_encode_calls == 10  # once per tick
    assert prm.score_batches == [8, 32] * 10
    diag = _diag(sim, sel)
    # the proposals RoVer scored (in float32, as the handle passes candidates to score)
    np.testing.assert_allclose(prm.conditioned_on[-1], diag.candidates[:8], atol=1e-7, rtol=0)
    handle = prm_sys.GetOutputPort("prm").Eval(prm_sys.GetMyContextFromRoot(sim.get_context()))
    assert "proposals" not in handle.cache  # Drake's cached handle is left as it was
