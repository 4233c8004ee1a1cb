"""The fixed scene-seed ranges: training, validation (all tuning) and evaluation never share a seed.

Every command that takes `--seeds NAME` reads these; `rover_drake/tasks/README.md` documents them. A scene seed
enters `Task.sample_scene` together with the task and condition, so one seed names a different scene in each of
the seven task-conditions, but a range stays disjoint from the others in every one of them.
"""

from __future__ import annotations

# name -> (first seed, one past the last)
SEED_RANGES: dict[str, tuple[int, int]] = {
    "train": (0, 50_000),  # demonstrations for the Diffusion Policy and the PRM
    "val": (50_000, 100_000),  # validation: every tuning decision and every held-out training metric
    "eval": (100_000, 150_000),  # evaluation only: nothing is trained or tuned on these
}


def seed_range(name: str) -> tuple[int, int]:
    """(first, stop) of the named range; ValueError listing the names otherwise."""
    if name not in SEED_RANGES:
        raise ValueError(f"unknown seed range {name!r}; expected one of {', '.join(SEED_RANGES)}")
    return SEED_RANGES[name]


def seeds(name: str, count: int, offset: int = 0) -> list[int]:
    """`count` consecutive seeds from the start of range `name` (after skipping `offset`), refusing to run past
    its end into the next range."""
    first, stop = seed_range(name)
    if int(count) != count or count < 0 or int(offset) != offset or offset < 0:
        raise ValueError(f"count and offset must be integers >= 0, got {count!r}, {offset!r}")
    if first + offset + count > stop:
        raise ValueError(f"{count} seeds from offset {offset} run past the end of range {name!r} "
                         f"({first}..{stop - 1})")
    return list(range(first + offset, first + offset + count))


def range_of_seed(seed: int) -> str:
    """The name of the range that `seed` belongs to."""
    for name, (first, stop) in SEED_RANGES.items():
        if first <= seed < stop:
            return name
    raise ValueError(f"seed {seed} lies in no named range ({SEED_RANGES})")
