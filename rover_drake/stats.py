"""Rank statistics shared by the evaluation and the PRM's validation metrics, and the interval and test statistics
of closed-loop success rates: the Wilson interval of one rate, and for two methods on the same scenes the sign test
and the interval of their difference (pure numpy and math)."""

from __future__ import annotations

import math

import numpy as np


def rankdata(x: np.ndarray) -> np.ndarray:
    """Ranks 0..n-1 of a 1-D array with ties given their average rank (scipy.stats.rankdata - 1, without scipy).
    NaNs rank above everything, each its own rank (NaN equals nothing)."""
    x = np.asarray(x, dtype=np.float64)
    order = np.argsort(x, kind="mergesort")
    ranks = np.empty(len(x))
    sorted_x = x[order]
    i = 0
    while i < len(x):
        j = i
        while j + 1 < len(x) and sorted_x[j + 1] == sorted_x[i]:
            j += 1
        ranks[order[i : j + 1]] = 0.5 * (i + j)
        i = j + 1
    return ranks


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation of two 1-D arrays (ties averaged); NaN when either side is constant or there are
    fewer than 2 values."""
    if len(a) < 2:
        return float("nan")
    ra, rb = rankdata(a), rankdata(b)
    ra -= ra.mean()
    rb -= rb.mean()
    den = float(np.sqrt((ra * ra).sum() * (rb * rb).sum()))
    return float((ra * rb).sum() / den) if den > 0 else float("nan")


def sign_test(wins: int, losses: int) -> float:
    """Two-sided exact sign test of paired outcomes: the chance, with a fair coin per differing scene, of a split
    at least as uneven as `wins` / `losses` (scenes only one method solved). 1.0 when no scene differs."""
    if int(wins) != wins or int(losses) != losses or wins < 0 or losses < 0:
        raise ValueError(f"wins and losses must be integers >= 0, got {wins!r} and {losses!r}")
    w, l = int(wins), int(losses)
    n = w + l
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(max(w, l), n + 1)) / 2 ** n
    return min(1.0, 2.0 * tail)


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95% Wilson score interval of a success rate; (0, 1) when n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def paired_difference_interval(both: int, won: int, lost: int, neither: int, z: float = 1.96) -> tuple[float, float]:
    """The 95% interval of the difference of two success rates measured on the same scenes, rate(a) - rate(b).

    Counts per scene: `both` solved it, `won` only a, `lost` only b, `neither`. Newcombe's hybrid score interval for
    paired data (Stat. Med. 1998, method 10): the Wilson intervals of the two rates combined with the phi
    correlation of the pairs, so that it narrows when the two methods succeed on the same scenes, which a test on
    independent samples would not see. Inside [-1, 1]; (-1, 1) with no scenes.
    """
    counts = (both, won, lost, neither)
    if any(int(c) != c or c < 0 for c in counts):
        raise ValueError(f"both, won, lost and neither must be integers >= 0, got {counts!r}")
    a, b, c, d = (int(x) for x in counts)
    n = a + b + c + d
    if n == 0:
        return -1.0, 1.0
    p1, p2 = (a + b) / n, (a + c) / n
    l1, u1 = wilson_interval(a + b, n, z)
    l2, u2 = wilson_interval(a + c, n, z)
    margins = (a + b) * (c + d) * (a + c) * (b + d)
    phi = (a * d - b * c) / math.sqrt(margins) if margins > 0 else 0.0
    delta = p1 - p2
    lo = delta - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2))
    hi = delta + math.sqrt(max(0.0, (u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2))
    return max(-1.0, lo), min(1.0, hi)
