"""Per-tick random streams: every draw is a function of (episode seed, tick, stream), never of history."""

from __future__ import annotations

import numpy as np

POLICY_STREAM = 0  # PolicySystem's proposals
SELECTOR_STREAM = 1  # RoVerSelector's expansions


def tick_rng(seed: int, tick: int, stream: int) -> np.random.Generator:
    """A generator that depends on (seed, tick, stream) only, so reruns and resumed episodes repeat exactly."""
    return np.random.default_rng([int(seed), int(tick), int(stream)])


def check_seed(seed: int) -> int:
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)
