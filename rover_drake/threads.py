"""How many torch CPU threads to use (bottom layer: the standard library only).

Worker processes (`rover-drake eval` with several workers, one episode each) use one thread each: they are one
process per core already, and OpenMP threads on cores that another process is using slow everything down many
times over (a PRM bench at 2 threads on a 2-core machine with one core busy took 37 ms per candidate against
2.3 ms). Single-process benchmarks default to `default_threads()`: the cores actually free.
"""

from __future__ import annotations

import os


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity; os.cpu_count() where affinity is unknown)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def busy_cores(load_1min: float | None = None) -> int:
    """Cores other processes keep busy, estimated from the 1-minute load average (rounded)."""
    if load_1min is None:
        try:
            load_1min = os.getloadavg()[0]
        except (AttributeError, OSError):
            return 0
    return max(0, int(load_1min + 0.5))


def default_threads(cores: int | None = None, load_1min: float | None = None) -> int:
    """Cores actually free: the available cores minus the busy ones, at least 1 (single-process benchmarks)."""
    cores = available_cores() if cores is None else cores
    return max(1, min(cores, cores - busy_cores(load_1min)))
