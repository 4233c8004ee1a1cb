"""Rectangular table regions and collision-free position sampling. Pure numpy, no Drake.

A `Region` is a union of axis-aligned rectangles in the world's x-y plane (metres). The `seen` and
`unseen_position` regions of a task are disjoint by construction (`tests/tasks/test_scenes.py` checks it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Rect:
    x: tuple[float, float]
    y: tuple[float, float]

    def __post_init__(self):
        if not (self.x[0] < self.x[1] and self.y[0] < self.y[1]):
            raise ValueError(f"Rect needs x = (lo, hi) and y = (lo, hi) with lo < hi, got x={self.x}, y={self.y}")

    @property
    def area(self) -> float:
        return (self.x[1] - self.x[0]) * (self.y[1] - self.y[0])

    def contains(self, xy, margin: float = 0.0) -> bool:
        in_x = self.x[0] - margin <= xy[0] <= self.x[1] + margin
        return bool(in_x and self.y[0] - margin <= xy[1] <= self.y[1] + margin)

    def overlaps(self, other: "Rect") -> bool:
        return self.x[0] < other.x[1] and other.x[0] < self.x[1] and self.y[0] < other.y[1] and other.y[0] < self.y[1]


@dataclass(frozen=True)
class Region:
    rects: tuple[Rect, ...]

    def contains(self, xy, margin: float = 0.0) -> bool:
        return any(r.contains(xy, margin) for r in self.rects)

    def overlaps(self, other: "Region") -> bool:
        return any(a.overlaps(b) for a in self.rects for b in other.rects)

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """A uniform point of the union (rectangles are assumed not to overlap each other)."""
        areas = np.array([r.area for r in self.rects])
        r = self.rects[int(rng.choice(len(self.rects), p=areas / areas.sum()))]
        return np.array([rng.uniform(*r.x), rng.uniform(*r.y)])


def region(*rects: tuple[tuple[float, float], tuple[float, float]]) -> Region:
    """`region(((x0, x1), (y0, y1)), ...)`: shorthand for a Region of Rects."""
    return Region(tuple(Rect(tuple(x), tuple(y)) for x, y in rects))


def sample_separated(
    rng: np.random.Generator,
    regions: list[Region],
    radii: list[float],
    fixed: list[tuple[np.ndarray, float]] = (),
    max_tries: int = 100_000,
) -> list[np.ndarray]:
    """One xy point per region such that discs of the given radii do not overlap each other or `fixed` discs.

    Rejection sampling of the whole set; raises RuntimeError if no layout is found (regions too small).
    """
    if len(regions) != len(radii):
        raise ValueError(f"need one radius per region, got {len(regions)} regions and {len(radii)} radii")
    for _ in range(max_tries):
        pts: list[np.ndarray] = []
        ok = True
        for reg, rad in zip(regions, radii):
            p = reg.sample(rng)
            others = [(q, r) for q, r in zip(pts, radii)] + list(fixed)
            if any(np.linalg.norm(p - q) < rad + r for q, r in others):
                ok = False
                break
            pts.append(p)
        if ok:
            return pts
    raise RuntimeError(f"no separated layout found in {max_tries} tries; the regions are too small for the objects")


# The right arm's part of the table (world frame, metres; the right arm's base is at (0, -0.25)).
# seen: the inner rectangle. unseen_position: a ring around it, 2 cm away from it on every side, still in reach.
SEEN_REGION = region(((0.38, 0.54), (-0.40, -0.12)))
UNSEEN_POSITION_REGION = region(
    ((0.56, 0.64), (-0.50, -0.02)),  # far band (away from the robot)
    ((0.32, 0.36), (-0.50, -0.02)),  # near band (close to the robot; the large bowl must stay on the table)
    ((0.36, 0.56), (-0.50, -0.42)),  # right band
    ((0.36, 0.56), (-0.10, -0.02)),  # left band (toward the middle of the table)
)
