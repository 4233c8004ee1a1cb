"""Rank statistics shared by the evaluation and the PRM's validation metrics, and the sign test for paired
closed-loop outcomes (pure numpy and math)."""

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
