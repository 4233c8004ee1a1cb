"""PolicySystem's observation history (n_obs_steps > 1): stacked oldest first, kept in the Context, reset cleanly."""

import numpy as np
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
