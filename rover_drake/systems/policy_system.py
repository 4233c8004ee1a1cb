"""PolicySystem: a base policy as a Drake system that outputs N proposals per control tick."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from rover_drake.interfaces import CAMERAS, OBS_STATE
from rover_drake.policies.base import as_chunks, check_policy
from rover_drake.station.lifetime import weak_callback
from rover_drake.systems.clock import Stopwatch, check_control_period, tick_index
from rover_drake.systems.seeding import POLICY_STREAM, check_seed, tick_rng
from rover_drake.systems.values import Proposals

HISTORY_KEYS = (*CAMERAS, OBS_STATE)  # what a policy with n_obs_steps > 1 receives stacked, oldest first


@dataclass(frozen=True)
class _History:
    """The observations of the last ticks (the images and state only), newest last; part of the Context.
    `tick`: the last tick the store event handled; `ticks`: each frame's tick (a tick whose frame no selection
    will read is skipped, see `selects_in`)."""

    tick: int = -1
    frames: tuple = ()
    ticks: tuple = ()

    def __deepcopy__(self, memo):
        return self  # immutable (frozen, read-only arrays): Drake's clone at every simulator step can share it


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)  # stored frames are shared by the Context's copies of _History, never written
    return a


class PolicySystem(LeafSystem):
    """Queries a base policy for N proposals from the tick's observation.

    Input port: `observation` (abstract dict of docs/interfaces.md, from ObservationSystem).
    Output port: `proposals` (abstract `Proposals`, actions [N, T, 7] in the policy's frame).
    Parameter: the seed. The policy's randomness comes from a generator seeded with (seed, tick index), so the
    output is a pure function of the Context: no episode state lives in `self`. The output is computed only when
    pulled, i.e. once per tick by the selector.

    A policy with `n_obs_steps = To > 1` (a Diffusion Policy, say) gets `overhead`, `wrist` as [To, H, W, 3] and
    `state` as [To, 8], oldest first; the earlier ticks' observations are abstract state of this system, stored at
    each tick by an update event, and at an episode's start the first observation stands in for the missing ones.

    Optional input port `selects_in` (vector 1, from RoVerSelector): the ticks from this one until the selector
    next queries the policy. A tick's frame is stored only when a query within To - 1 ticks can read it, so
    between the chunks of a chunked policy the cameras are not rendered for nothing (with Ta = 4 and To = 2, two
    ticks in four render nothing). Unconnected: every tick is stored.
    """

    __slots__ = ()  # see station/lifetime.py: keeps the diagram collectable

    def __init__(self, policy: Any, num_proposals: int = 8, control_period: float = 0.1, seed: int = 0) -> None:
        super().__init__()
        check_policy(policy)
        if int(num_proposals) != num_proposals or num_proposals < 1:
            raise ValueError(f"num_proposals must be an integer >= 1, got {num_proposals!r}")
        self._policy = policy
        self._n = int(num_proposals)
        self._dt = check_control_period(control_period)
        self._obs = self.DeclareAbstractInputPort("observation", AbstractValue.Make({}))
        self._seed = self.DeclareNumericParameter(BasicVector([float(check_seed(seed))]))
        self._steps = int(getattr(policy, "n_obs_steps", 1))
        if self._steps < 1:
            raise ValueError(f"policy.n_obs_steps must be an integer >= 1, got {self._steps!r}")
        self._history = None
        self._selects_in = None
        if self._steps > 1:
            self._selects_in = self.DeclareVectorInputPort("selects_in", 1)
            self._history = self.DeclareAbstractState(AbstractValue.Make(_History()))
            self.DeclarePeriodicUnrestrictedUpdateEvent(self._dt, 0.0, weak_callback(self._store))
            self.DeclarePerStepUnrestrictedUpdateEvent(weak_callback(self._store))
        self.DeclareAbstractOutputPort("proposals", lambda: AbstractValue.Make(Proposals(np.zeros((0, 1, 7)))),
                                       weak_callback(self._calc))

    def set_seed(self, context, seed: int) -> None:
        context.get_mutable_numeric_parameter(self._seed).SetAtIndex(0, float(check_seed(seed)))

    @property
    def policy(self) -> Any:
        return self._policy

    @property
    def num_proposals(self) -> int:
        return self._n

    def policy_input(self, context) -> dict:
        """What the policy sees at this context: the observation, with the history stacked in when To > 1."""
        obs = self._obs.Eval(context)
        if self._history is None:
            return obs
        k = tick_index(context.get_time(), self._dt)
        ticks, past = self._past(context, k)
        missing = sorted(set(range(max(k - self._steps + 1, 0), k)) - set(ticks))
        if missing:
            raise RuntimeError(f"PolicySystem: the observations of ticks {missing} were not stored, but the policy "
                               f"is queried at tick {k} with n_obs_steps={self._steps}; the `selects_in` input "
                               "must not exceed the ticks until the next query")
        frames = (*past, {key: obs[key] for key in HISTORY_KEYS})
        frames = (frames[0],) * (self._steps - len(frames)) + frames
        return {**obs, **{key: np.stack([f[key] for f in frames]) for key in HISTORY_KEYS}}

    def _past(self, context, k: int) -> tuple[tuple, tuple]:
        """(ticks, frames) stored for ticks before `k`, at most To - 1 of them, oldest first."""
        hist = context.get_abstract_state(self._history).get_value()
        keep = [i for i, tick in enumerate(hist.ticks) if tick < k][-(self._steps - 1):]
        return tuple(hist.ticks[i] for i in keep), tuple(hist.frames[i] for i in keep)

    def _store(self, context, state):
        k = tick_index(context.get_time(), self._dt)
        hist = context.get_abstract_state(self._history).get_value()
        if hist.tick >= k:
            return EventStatus.DidNothing()
        ticks, frames = self._past(context, k)
        if (self._selects_in.HasValue(context)
                and self._selects_in.Eval(context)[0] > self._steps - 1):  # no query within To - 1 ticks reads it
            new = _History(tick=k, frames=frames, ticks=ticks)
        else:
            obs = self._obs.Eval(context)
            frame = {key: _frozen(np.array(obs[key])) for key in HISTORY_KEYS}
            new = _History(tick=k, frames=(*frames, frame), ticks=(*ticks, k))
        state.get_mutable_abstract_state(self._history).set_value(new)
        return EventStatus.Succeeded()

    def _calc(self, context, output) -> None:
        t0 = time.perf_counter()
        obs = self.policy_input(context)
        render_s = time.perf_counter() - t0  # the first reader of the observation renders the cameras
        tick = tick_index(context.get_time(), self._dt)
        seed = int(context.get_numeric_parameter(self._seed).GetAtIndex(0))
        sw = Stopwatch()
        with sw("policy"):
            raw = self._policy.predict_action(obs, self._n, tick_rng(seed, tick, POLICY_STREAM))
        actions = as_chunks(raw, self._n, int(self._policy.chunk_length))
        output.set_value(Proposals(actions=actions, frame=self._policy.frame,
                                   chunk_length=int(self._policy.chunk_length), tick=tick,
                                   timings={"render": render_s, **sw.seconds}))
