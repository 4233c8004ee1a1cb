"""Values passed between the RoVer systems, and small helpers they share (no LeafSystem here)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def tick_index(t: float, control_period: float) -> int:
    """The control tick that time t falls in: floor(t / dt), robust to float round-off at the tick itself."""
    return int(math.floor(t / control_period + 1e-6))


def tick_rng(seed: int, tick: int, stream: int) -> np.random.Generator:
    """A generator that depends on (seed, tick, stream) only, so reruns and resumed episodes repeat exactly."""
    return np.random.default_rng([int(seed), int(tick), int(stream)])


def image_to_rgb(image) -> np.ndarray:
    """A Drake ImageRgba8U as a contiguous uint8 [H, W, 3] array (the observation form)."""
    data = np.asarray(image.data)
    if data.ndim != 3 or data.shape[2] < 3:
        raise ValueError(f"expected an RGBA image [H, W, 4], got an array of shape {data.shape}")
    return np.ascontiguousarray(data[:, :, :3], dtype=np.uint8)


def check_control_period(control_period: float) -> float:
    if not (math.isfinite(control_period) and control_period > 0):
        raise ValueError(f"control_period must be a positive number of seconds, got {control_period!r}")
    return float(control_period)


def check_seed(seed: int) -> int:
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


class Stopwatch:
    """Accumulates wall seconds under names; `with sw("policy"): ...`."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def __call__(self, name: str):
        sw = self

        class _Ctx:
            def __enter__(self):
                self.t = time.perf_counter()

            def __exit__(self, *exc):
                sw.seconds[name] = sw.seconds.get(name, 0.0) + time.perf_counter() - self.t

        return _Ctx()


@dataclass
class Proposals:
    """PolicySystem's output for one tick: N proposals in the policy's own frame."""

    actions: np.ndarray  # [N, T, 7] float64 (T = 1 for single-action policies), may hold NaN (the selector drops it)
    frame: str = "world"
    chunk_length: int = 1
    tick: int = -1
    obs: dict | None = None  # the observation the proposals came from (images, state, instruction, time)
    timings: dict = field(default_factory=dict)  # seconds: "render", "policy"


@dataclass
class PrmHandle:
    """PrmSystem's output for one tick: the PRM and this tick's perception cache, scored without re-encoding."""

    prm: Any = None
    cache: Any = None
    tick: int = -1
    timings: dict = field(default_factory=dict)  # seconds: "render", "pre_encode"

    def score(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rewards [K], directions [K, 6]) as float64 numpy for candidate actions [K, 7]."""
        if self.prm is None:
            raise ValueError("this PrmHandle holds no PRM (was the PrmSystem's output evaluated?)")
        rewards, dirs = self.prm.score(self.cache, np.asarray(actions, dtype=np.float32))
        return _np(rewards), _np(dirs)


def _np(x) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)


@dataclass
class Diagnostics:
    """RoVerSelector's diagnostics output: what the latest tick did."""

    tick: int = -1
    source: str = "none"  # "select" (a fresh selection), "chunk" (a later step of a chosen chunk), "none"
    candidates: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))  # world frame
    rewards: np.ndarray = field(default_factory=lambda: np.zeros(0))
    directions: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    parents: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    chosen: int = -1
    chosen_parent: int = -1
    action: np.ndarray = field(default_factory=lambda: np.zeros(7))
    fallback: str = "none"
    fallback_counts: dict = field(default_factory=dict)  # cumulative over the episode
    timings_ms: dict = field(default_factory=dict)  # render, policy, pre_encode, expand, score, total
