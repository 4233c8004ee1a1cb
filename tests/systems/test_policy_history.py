"""PolicySystem's observation history (n_obs_steps > 1): stacked oldest first, kept in the Context, reset cleanly."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from systems_doubles import build

from rover_drake.interfaces import OBS_STATE


class HistoryPolicy:
    """Moves +x at a constant rate and records the stacked state and image stacks it was given."""

    frame, chunk_length, n_obs_steps = "world", 1, 2

    def __init__(self):
        self.seen = []

    def predict_action(self, obs, n, rng):
        assert obs[OBS_STATE].shape == (2, 8) and obs["overhead"].ndim == 4 and obs["overhead"].shape[0] == 2
        self.seen.append((obs["time"], obs[OBS_STATE].copy(), rng.normal()))
        return np.tile([0.5, 0, 0, 0, 0, 0, -1.0], (n, 1))


def _episode(diagram, sim):
    context = sim.get_mutable_context()
    context.SetTime(0.0)
    context.SetTimeStateAndParametersFrom(diagram.CreateDefaultContext())
    sim.Initialize()
    sim.AdvanceTo(0.45)


def test_history_is_the_previous_tick_then_this_one_and_repeats_the_first():
    pol = HistoryPolicy()
    d, st, _, _, _ = build(pol, None, N=1, M=0)
    sim = Simulator(d)
    _episode(d, sim)
    times = [t for t, _, _ in pol.seen]
    assert np.allclose(times, [0.0, 0.1, 0.2, 0.3, 0.4])
    first = pol.seen[0][1]
    np.testing.assert_array_equal(first[0], first[1])  # at the start the first observation stands in
    for (_, prev, _), (_, now, _) in zip(pol.seen, pol.seen[1:]):
        np.testing.assert_array_equal(now[0], prev[1])  # the older frame is last tick's newer one
        assert now[1][0] > now[0][0]  # and the arm moved in between


def test_two_episodes_in_one_diagram_see_the_same_histories():
    pol = HistoryPolicy()
    d, _, _, _, _ = build(pol, None, N=1, M=0)
    sim = Simulator(d)
    _episode(d, sim)
    first = list(pol.seen)
    pol.seen.clear()
    _episode(d, sim)  # a reset Context: no frame of the last episode leaks in
    assert len(first) == len(pol.seen) == 5
    for (t1, s1, r1), (t2, s2, r2) in zip(first, pol.seen):
        assert t1 == t2 and r1 == r2
        np.testing.assert_array_equal(s1, s2)


class ChunkHistoryPolicy(HistoryPolicy):
    """HistoryPolicy with chunks of 4 and `n_obs_steps` frames (the shipped DP: Ta = 4, To = 2)."""

    chunk_length = 4

    def __init__(self, n_obs_steps):
        super().__init__()
        self.n_obs_steps = n_obs_steps

    def predict_action(self, obs, n, rng):
        assert obs[OBS_STATE].shape == (self.n_obs_steps, 8)
        self.seen.append((obs["time"], obs[OBS_STATE].copy(), rng.normal()))
        return np.tile([0.5, 0, 0, 0, 0, 0, -1.0], (n, 4, 1))


@pytest.mark.parametrize("to", [2, 3])
def test_a_chunked_policy_renders_only_the_frames_its_selections_read(to):
    """Wired to the selector's `selects_in`, the PolicySystem stores (and so renders) a tick's frame only when a
    selection within To - 1 ticks reads it; the policy sees exactly the histories of storing every tick."""
    runs = {}
    for wired in (True, False):
        pol = ChunkHistoryPolicy(to)
        d, st, _, _, _ = build(pol, None, N=1, M=0, selects_in=wired)
        sim = Simulator(d)
        context = sim.get_mutable_context()
        context.SetTimeStateAndParametersFrom(d.CreateDefaultContext())
        sim.Initialize()
        sim.AdvanceTo(1.25)  # ticks 0-12: selections at 0, 4, 8, 12
        runs[wired] = (pol.seen, st.render_calls)
    (seen, renders), (seen_all, renders_all) = runs[True], runs[False]
    assert [t for t, _, _ in seen] == [t for t, _, _ in seen_all] == pytest.approx([0.0, 0.4, 0.8, 1.2])
    for (_, s1, r1), (_, s2, r2) in zip(seen, seen_all):
        np.testing.assert_array_equal(s1, s2)
        assert r1 == r2
    assert np.all(np.diff(seen[-1][1][:, 0]) > 0)  # the To frames are consecutive ticks: the arm moved between
    read = {k for q in (0, 4, 8, 12) for k in range(max(q - to + 1, 0), q + 1)}  # the ticks a selection reads
    assert renders_all == 2 * 13 and renders == 2 * len(read), (renders, renders_all)


def test_a_selects_in_that_overstates_the_wait_is_caught():
    pol = HistoryPolicy()  # chunk_length 1: it is queried every tick, but told no query comes
    d, _, _, _, _ = build(pol, None, N=1, M=0, selects_in=99.0)
    sim = Simulator(d)
    sim.Initialize()
    with pytest.raises(RuntimeError, match=r"ticks \[0\] were not stored"):
        sim.AdvanceTo(0.15)
