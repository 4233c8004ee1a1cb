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

    def __call__(self, name: str):
        sw = self

        class _Ctx:
            def __enter__(self):
                self.t = time.perf_counter()

            def __exit__(self, *exc):
                sw.seconds[name] = sw.seconds.get(name, 0.0) + time.perf_counter() - self.t

        return _Ctx()
