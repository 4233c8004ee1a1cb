"""Control ticks and wall-clock timing shared by the RoVer systems."""

from __future__ import annotations

import math
import time


def tick_index(t: float, control_period: float) -> int:
    """The control tick that time t falls in: floor(t / dt), robust to float round-off at the tick itself."""
    return int(math.floor(t / control_period + 1e-6))


def check_control_period(control_period: float) -> float:
    if not (math.isfinite(control_period) and control_period > 0):
        raise ValueError(f"control_period must be a positive number of seconds, got {control_period!r}")
    return float(control_period)


class Stopwatch:
    """Accumulates wall seconds under names; `with sw("policy"): ...`."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def __call__(self, name: str) -> "_Timing":
        return _Timing(self.seconds, name)


class _Timing:
    """One timed block of a Stopwatch (a module-level class: a class made per call is cyclic garbage per tick)."""

    __slots__ = ("seconds", "name", "t")

    def __init__(self, seconds: dict, name: str) -> None:
        self.seconds, self.name, self.t = seconds, name, 0.0

    def __enter__(self) -> None:
        self.t = time.perf_counter()

    def __exit__(self, *exc) -> None:
        self.seconds[self.name] = self.seconds.get(self.name, 0.0) + time.perf_counter() - self.t
