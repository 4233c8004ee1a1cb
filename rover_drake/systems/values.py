"""The values that pass between the RoVer systems' ports: proposals, the PRM handle, the selector's diagnostics."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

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
    """`rover_select`'s score function over one PrmHandle, conditioned on the tick's proposals when rover_select
    passes them (`condition=scorer.condition`)."""

    def __init__(self, handle: PrmHandle) -> None:
        self.handle = handle

    def condition(self, proposals: np.ndarray) -> None:
        self.handle = self.handle.conditioned(proposals)

    def __call__(self, actions: np.ndarray):
        return self.handle.score(actions)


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
