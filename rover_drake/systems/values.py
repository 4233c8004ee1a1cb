"""The values that pass between the RoVer systems' ports: proposals, the PRM handle, the selector's diagnostics."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from rover_drake.interfaces import ACTION_DIM, POSE_DIM


@dataclass
class Proposals:
    """PolicySystem's output for one tick: N proposals in the policy's own frame."""

    actions: np.ndarray  # [N, T, 7] float64 (T = 1 for single-action policies), may hold NaN (the selector drops it)
    frame: str = "world"
    chunk_length: int = 1
    tick: int = -1
    timings: dict = field(default_factory=dict)  # seconds: "render" (pulling the observation), "policy"


@dataclass
class PrmHandle:
    """PrmSystem's output for one tick: the PRM and this tick's perception cache, scored without re-encoding."""

    prm: Any = None
    cache: Any = None
    tick: int = -1
    timings: dict = field(default_factory=dict)  # seconds: "render" (pulling the observation), "pre_encode"

    def score(self, actions: np.ndarray):
        """(rewards [K], directions [K, 6]) for candidate actions [K, 7], as the PRM returns them (torch tensors
        for RoVerPrm; `rover_select` converts them to numpy)."""
        if self.prm is None:
            raise ValueError("this PrmHandle holds no PRM (was the PrmSystem's output evaluated?)")
        return self.prm.score(self.cache, np.asarray(actions, dtype=np.float32))

    def conditioned(self, proposals: np.ndarray) -> "PrmHandle":
        """This handle with its cache conditioned on the tick's proposals [N, 7] (`RoVerPrm.condition`, for a PRM
        with proposal context); itself where the PRM takes none. A new handle: Drake's cached one stays as it is."""
        condition = getattr(self.prm, "condition", None)
        if condition is None:
            return self
        return replace(self, cache=condition(self.cache, np.asarray(proposals, dtype=np.float32)))


class HandleScorer:
    """`rover_select`'s score function over one tick's PrmHandle, conditioned on the tick's proposals when
    rover_select passes them (`condition=scorer.condition`).

    The handle is given, or pulled by `pull()` at the first score call (a Best-of-1 tick without expansion then
    never encodes); the seconds spent pulling and conditioning it are `eval_s`. With `tolerate_refusal` a PRM's
    refusal (FloatingPointError, from pulling or from scoring) becomes non-finite scores, counted in `refused`, so
    that the selection falls back instead of stopping the robot mid-episode; without it the error propagates.
    `handle` is the handle scored with (a conditioned copy, the given or pulled one kept), once the first call made
    it.
    """

    def __init__(self, handle: PrmHandle | None = None, *, pull: Callable[[], PrmHandle] | None = None,
                 tolerate_refusal: bool = False) -> None:
        if (handle is None) == (pull is None):
            raise ValueError("HandleScorer needs either a PrmHandle or a pull function, not both or neither")
        self._base, self._pull = handle, pull
        self._proposals: np.ndarray | None = None
        self._tolerate = bool(tolerate_refusal)
        self.handle: PrmHandle | None = None
        self.eval_s = 0.0  # seconds pulling the handle (a pull's render and pre_encode) and conditioning it
        self.refused = 0

    def condition(self, proposals: np.ndarray) -> None:
        """Scores from now on against the handle conditioned on `proposals` [N, 7] (rover_select calls it once,
        before its first score call)."""
        self._proposals = proposals
        self.handle = None

    def __call__(self, actions: np.ndarray):
        try:
            if self.handle is None:
                t = time.perf_counter()
                if self._base is None:
                    self._base = self._pull()
                self.handle = self._base
                if self._proposals is not None:
                    self.handle = self._base.conditioned(self._proposals)
                self.eval_s = time.perf_counter() - t
            return self.handle.score(actions)
        except FloatingPointError:
            if not self._tolerate:
                raise
            self.refused += 1
            return np.full(len(actions), np.nan), np.full((len(actions), POSE_DIM), np.nan)


# Cumulative per-episode counters in Diagnostics.counters. Fallbacks that picked the action: best_finite,
# first_finite_proposal, hold. Events that did not: NaN/inf proposals dropped, unusable PRM directions (Gaussian
# expansion instead), score calls the PRM refused (FloatingPointError), candidates changed by clipping to [-1, 1].
COUNTER_KEYS = ("best_finite", "first_finite_proposal", "hold", "nonfinite_proposals", "bad_directions",
                "prm_refused", "clipped")


@dataclass
class Diagnostics:
    """RoVerSelector's diagnostics output: what the latest tick did."""

    tick: int = -1
    source: str = "none"  # "select" (a fresh selection), "chunk" (a later step of a chosen chunk), "none"
    candidates: np.ndarray = field(default_factory=lambda: np.zeros((0, ACTION_DIM)))  # world frame
    rewards: np.ndarray = field(default_factory=lambda: np.zeros(0))
    directions: np.ndarray = field(default_factory=lambda: np.zeros((0, POSE_DIM)))
    parents: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    chosen: int = -1
    chosen_parent: int = -1
    action: np.ndarray = field(default_factory=lambda: np.zeros(ACTION_DIM))
    fallback: str = "none"
    counters: dict = field(default_factory=dict)  # cumulative over the episode, keys COUNTER_KEYS
    timings_ms: dict = field(default_factory=dict)  # render, policy, pre_encode, expand, score, total
