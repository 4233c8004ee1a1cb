"""RoVerSelector: Algorithm 1 of the RoVer paper as a Drake system, with the executed action held between ticks."""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from rover_drake.interfaces import ACTION_DIM, STATE_DIM
from rover_drake.station.lifetime import weak_callback
from rover_drake.systems.clock import check_control_period, tick_index
from rover_drake.systems.seeding import SELECTOR_STREAM, check_seed, tick_rng
from rover_drake.systems.values import COUNTER_KEYS, Diagnostics, HandleScorer, PrmHandle, Proposals
from rover_drake.tts import FALLBACK_HOLD, FALLBACK_NONE, TtsConfig, rover_select
from rover_drake.tts.frames import local_to_world, state_rotation
from rover_drake.tts.rover import TtsResult, clip_pose, hold_action


@dataclass
class _Held:
    """The selector's per-episode state: the action executed during the current tick, and any chunk in progress."""

    tick: int = -1
    action: np.ndarray = field(default_factory=lambda: hold_action(None))
    chunk: np.ndarray | None = None  # [T, 7] in the policy's frame; step 0 already executed
    chunk_start: int = -1
    chunk_frame: str = "world"
    diagnostics: Diagnostics = field(default_factory=Diagnostics)
    counts: dict = field(default_factory=lambda: {k: 0 for k in COUNTER_KEYS})

    def __deepcopy__(self, memo):
        # Drake clones abstract state at every simulator step; the arrays inside are frozen (read-only) when
        # stored, so sharing them is safe and keeps a step's clone cheap.
        return _Held(self.tick, self.action, self.chunk, self.chunk_start, self.chunk_frame, self.diagnostics,
                     dict(self.counts))


def _freeze(held: _Held) -> _Held:
    """Makes every array a stored _Held refers to read-only (see _Held.__deepcopy__)."""
    arrays = [held.action, held.chunk]
    d = held.diagnostics
    arrays += [d.candidates, d.rewards, d.directions, d.parents, d.action]
    for a in arrays:
        if isinstance(a, np.ndarray):
            a.setflags(write=False)
    return held


@dataclass
class _Selection:
    action: np.ndarray
    held: _Held


class RoVerSelector(LeafSystem):
    """Direction-guided test-time scaling over a base policy's proposals (RoVer, Algorithm 1).

    Input ports: `proposals` (abstract `Proposals`, from PolicySystem), `prm` (abstract `PrmHandle`, from
    PrmSystem; may stay unconnected when N = 1 and M = 0), `state` (vector 8, the arm state, for local-frame
    conversion and the hold fallback).
    Output ports: `action` (vector 7, world frame), `diagnostics` (abstract `Diagnostics`) and `gripper_onehot`
    (2, the last executed gripper command; no feedthrough, for observers that must not depend on this tick).

    Timing: at each control tick t_k the `action` output is computed from the inputs at t_k (so a controller that
    samples it at t_k executes the selection made from the observation at t_k: no one-tick lag). An unrestricted
    update at the first simulator step of the tick (per-step, plus a periodic event so that the simulator stops at
    every t_k), which Drake runs before any discrete update and from the same pre-update Context, stores the result
    (one computation, shared through a cache entry); from then until the next tick the output returns the stored
    action: it is held. Only the selection pulls the policy and the PRM, so they run once per tick. The tick index
    is floor(t / dt + 1e-6), so events that other systems' periods put a few ulps before k * dt count as tick k.

    Candidates: local-frame proposals are rotated to the world frame first; chunked proposals are expanded and
    scored by their first action (with `chunk_score_steps` S > 1, by the mean reward of it and their chunk's next
    S - 1 steps, all at this tick's observation), and the chosen chunk then executes step by step (its later steps
    converted with the pose at their own tick), unless `reselect_every_step`. A NaN/inf proposal or score never
    reaches the robot: such proposals are dropped, such scores ignored, and the fallbacks are counted in the
    diagnostics.
    """

    __slots__ = ()  # see station/lifetime.py: keeps the diagram collectable

    def __init__(
        self,
        config: TtsConfig | None = None,
        control_period: float = 0.1,
        seed: int = 0,
        reselect_every_step: bool = False,
        initial_gripper_closed: bool = False,
    ) -> None:
        super().__init__()
        self._cfg = config if config is not None else TtsConfig()
        if not isinstance(self._cfg, TtsConfig):
            raise ValueError(f"config must be a TtsConfig, got {type(config).__name__}")
        self._dt = check_control_period(control_period)
        self._reselect = bool(reselect_every_step)
        self._proposals = self.DeclareAbstractInputPort("proposals", AbstractValue.Make(Proposals(np.zeros((0, 1, 7)))))
        self._prm = self.DeclareAbstractInputPort("prm", AbstractValue.Make(PrmHandle()))
        self._state = self.DeclareVectorInputPort("state", STATE_DIM)
        self._seed = self.DeclareNumericParameter(BasicVector([float(check_seed(seed))]))
        initial = hold_action(np.r_[np.zeros(6), 0.0, 1.0] if initial_gripper_closed else None)
        self._held = self.DeclareAbstractState(AbstractValue.Make(_Held(action=initial)))
        # the index, not the CacheEntry: a stored CacheEntry would hold the system from C++
        self._selection = self.DeclareCacheEntry("selection", _value_producer(weak_callback(self._calc_selection))
                                                 ).cache_index()
        self.DeclareVectorOutputPort("action", ACTION_DIM, weak_callback(self._calc_action))
        self.DeclareAbstractOutputPort("diagnostics", lambda: AbstractValue.Make(Diagnostics()),
                                       weak_callback(self._calc_diagnostics))
        # The last executed gripper command as a one-hot [open, closed]: depends on the held state only, so it can
        # feed the observation without an algebraic loop.
        self.DeclareVectorOutputPort("gripper_onehot", 2, weak_callback(self._calc_onehot),
                                     prerequisites_of_calc={self.abstract_state_ticket(self._held_index())})
        # Ticks until the next fresh selection (0: this tick), from the held state alone: a PolicySystem with
        # history stores only the frames a selection will read (PolicySystem's `selects_in`).
        self.DeclareVectorOutputPort("selects_in", 1, weak_callback(self._calc_selects_in),
                                     prerequisites_of_calc={self.abstract_state_ticket(self._held_index()),
                                                            self.time_ticket()})
        # The periodic event makes the simulator stop at every tick; the per-step event stores the tick's selection
        # at the first simulator step that reaches the tick, whichever system's event brought it there (other
        # systems' periods put their events a few ulps before k * dt), so it is computed once per tick.
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._dt, 0.0, weak_callback(self._update))
        self.DeclarePerStepUnrestrictedUpdateEvent(weak_callback(self._update))

    def _held_index(self):
        from pydrake.systems.framework import AbstractStateIndex

        return AbstractStateIndex(self._held)

    @property
    def config(self) -> TtsConfig:
        return self._cfg

    def set_seed(self, context, seed: int) -> None:
        context.get_mutable_numeric_parameter(self._seed).SetAtIndex(0, float(check_seed(seed)))

    # ---- the selection, once per tick ----
    def _current(self, context) -> _Held:
        """The held state after this tick's selection (the stored one once the tick's update has run)."""
        held = context.get_abstract_state(self._held).get_value()
        if held.tick >= tick_index(context.get_time(), self._dt):
            return held
        return self.get_cache_entry(self._selection).Eval(context).held

    def _calc_action(self, context, output) -> None:
        output.SetFromVector(self._current(context).action)

    def last_diagnostics(self, context) -> Diagnostics:
        """The diagnostics of the latest executed tick, read from the state (computes nothing)."""
        return context.get_abstract_state(self._held).get_value().diagnostics

    def _calc_onehot(self, context, output) -> None:
        closed = context.get_abstract_state(self._held).get_value().action[-1] >= 0.0
        output.SetFromVector([0.0, 1.0] if closed else [1.0, 0.0])

    def _next_selection(self, held: _Held) -> int:
        """The tick of the fresh selection after `held`'s: the end of its chunk, or the next tick."""
        if self._reselect or held.chunk is None:
            return held.tick + 1
        return held.chunk_start + len(held.chunk)

    def _calc_selects_in(self, context, output) -> None:
        # Before this tick's update `held` is the previous tick's, after it this tick's: right from either.
        held = context.get_abstract_state(self._held).get_value()
        output.SetFromVector([float(max(self._next_selection(held) - tick_index(context.get_time(), self._dt), 0))])

    def _calc_diagnostics(self, context, output) -> None:
        output.set_value(self._current(context).diagnostics)

    def _update(self, context, state):
        held = context.get_abstract_state(self._held).get_value()
        if held.tick >= tick_index(context.get_time(), self._dt):
            return EventStatus.DidNothing()
        state.get_mutable_abstract_state(self._held).set_value(_freeze(copy.deepcopy(self.get_cache_entry(self._selection).Eval(context).held)))
        return EventStatus.Succeeded()

    def _calc_selection(self, context, value) -> None:
        t_start = time.perf_counter()
        prev = context.get_abstract_state(self._held).get_value()
        k = tick_index(context.get_time(), self._dt)
        arm = np.asarray(self._state.Eval(context), dtype=np.float64)
        if k < self._next_selection(prev):  # k > prev.tick here: inside the chunk selected earlier
            held = _continue_chunk(prev, k, arm)
        else:
            held = self._select(context, prev, k, arm)
        held.diagnostics.timings_ms["total"] = 1e3 * (time.perf_counter() - t_start)
        value.set_value(_Selection(held.action, held))

    def _select(self, context, prev: _Held, k: int, arm: np.ndarray) -> _Held:
        """A fresh selection from this tick's proposals (Algorithm 1 through `rover_select`)."""
        props: Proposals = self._proposals.Eval(context)
        actions = np.asarray(props.actions, dtype=np.float64)
        if actions.ndim != 3 or actions.shape[0] < 1 or actions.shape[2] != ACTION_DIM:
            raise ValueError(f"RoVerSelector: proposals must have shape [N, T, {ACTION_DIM}] (N >= 1), "
                             f"got {actions.shape}")
        if actions.shape[0] != self._cfg.num_proposals:
            raise ValueError(f"RoVerSelector: {actions.shape[0]} proposals arrived but TtsConfig.num_proposals is "
                             f"{self._cfg.num_proposals}; build the PolicySystem with the config's N")
        if props.frame not in ("world", "local"):
            raise ValueError(f"RoVerSelector: proposals.frame must be 'world' or 'local', got {props.frame!r}")
        first, later = actions[:, 0, :], actions[:, 1:, :]
        if props.frame == "local":
            first = local_to_world(first, state_rotation(arm))
            later = local_to_world(later, state_rotation(arm))
        hold = hold_action(arm)
        # pulls the `prm` input only when a score is needed (Best-of-1 without expansion never encodes); a PRM's
        # refusal becomes non-finite scores, a fallback counted in prm_refused
        scorer = HandleScorer(pull=_prm_pull(self._prm, context), tolerate_refusal=True)
        seed = int(context.get_numeric_parameter(self._seed).GetAtIndex(0))
        res = rover_select(first, scorer, self._cfg, tick_rng(seed, k, SELECTOR_STREAM), hold=hold,
                           later=None if self._reselect else later, condition=scorer.condition)
        action = np.asarray(res.action, dtype=np.float64)
        if not np.all(np.isfinite(action)):  # unreachable by construction; the robot must never see it
            action, res.fallback = hold, FALLBACK_HOLD
        counts = dict(prev.counts)
        if res.fallback != FALLBACK_NONE:
            counts[res.fallback] = counts.get(res.fallback, 0) + 1
        counts["nonfinite_proposals"] += res.nonfinite_proposals
        counts["bad_directions"] += res.bad_directions
        counts["prm_refused"] += scorer.refused
        counts["clipped"] += res.clipped

        chunk = None
        if props.chunk_length > 1 and res.chosen_parent >= 0 and not self._reselect:
            chunk = actions[res.chosen_parent].copy()
            chunk[0] = action  # step 0 executes now (world frame); later steps stay in the policy's frame
        diag = Diagnostics(tick=k, source="select", candidates=res.candidates, rewards=res.rewards,
                           directions=res.directions, parents=res.parents, chosen=res.chosen,
                           chosen_parent=res.chosen_parent, action=action, fallback=res.fallback,
                           counters=dict(counts), timings_ms=_timings_ms(props, scorer, res))
        return _Held(tick=k, action=action, chunk=chunk, chunk_start=k, chunk_frame=props.frame, diagnostics=diag,
                     counts=counts)


def _continue_chunk(prev: _Held, k: int, arm: np.ndarray) -> _Held:
    """Step k - chunk_start of the chunk chosen earlier (converted with this tick's pose if local)."""
    step = prev.chunk[k - prev.chunk_start].copy()
    if prev.chunk_frame == "local":
        step = local_to_world(step, state_rotation(arm))
    counts = dict(prev.counts)
    fallback = FALLBACK_NONE
    if not np.all(np.isfinite(step)):
        step, fallback = hold_action(arm), FALLBACK_HOLD
        counts["hold"] += 1
    step, clipped = clip_pose(step[None])  # a later step, or a rotated local one, may leave [-1, 1]
    step = step[0]
    counts["clipped"] += clipped
    diag = Diagnostics(tick=k, source="chunk", candidates=step[None], chosen=0,
                       chosen_parent=prev.diagnostics.chosen_parent, action=step, fallback=fallback,
                       counters=dict(counts))
    return _Held(tick=k, action=step, chunk=prev.chunk, chunk_start=prev.chunk_start, chunk_frame=prev.chunk_frame,
                 diagnostics=diag, counts=counts)


def _prm_pull(port, context):
    """Pulls the `prm` input (its render and pre_encode run then), refusing an unconnected one clearly."""

    def pull() -> PrmHandle:
        if not port.HasValue(context):  # HasValue already evaluates a connected port: eval_s times both
            raise ValueError("RoVerSelector: the `prm` input is not connected; connect a PrmSystem or "
                             "use N = 1, M = 0 (the base policy alone)")
        return port.Eval(context)

    return pull


def _timings_ms(props: Proposals, scorer: HandleScorer, res: TtsResult) -> dict:
    """Milliseconds per stage of one selection tick (the caller adds "total")."""
    h = scorer.handle.timings if scorer.handle is not None else {}
    return {
        "render": 1e3 * (props.timings.get("render", 0.0) + h.get("render", 0.0)),
        "policy": 1e3 * props.timings.get("policy", 0.0),
        "pre_encode": 1e3 * h.get("pre_encode", 0.0),
        "expand": 1e3 * res.timings.get("expand", 0.0),
        "score": 1e3 * (res.timings.get("score", 0.0) - scorer.eval_s),
    }


def _value_producer(calc):
    from pydrake.systems.framework import ValueProducer

    model = AbstractValue.Make(_Selection(np.zeros(ACTION_DIM), _Held()))
    return ValueProducer(allocate=model.Clone, calc=calc)
