"""The gripper by vote: the discrete gripper is never noised; the N proposals vote on it (paper, Baseline Methods)."""

from __future__ import annotations

import numpy as np

from rover_drake.interfaces import ACTION_DIM


def gripper_vote(proposals: np.ndarray) -> float:
    """The gripper value every candidate gets, chosen by a sign vote across the N proposals.

    A proposal votes "close" when g >= 0 (the station's rule) and "open" otherwise; non-finite g values do not
    vote. The majority wins. A tie is broken by the sign of the mean g of the voters (a confident side wins); an
    exact zero mean closes, like g = 0 does. The returned value is the mean g of the winning voters, clipped to
    [-1, 1], so that with N = 1 the candidate keeps the base policy's (in-range) value.

    Raises ValueError when no proposal has a finite g.
    """
    proposals = np.asarray(proposals, dtype=np.float64)
    if proposals.ndim != 2 or proposals.shape[1] != ACTION_DIM:
        raise ValueError(f"proposals must have shape [N, {ACTION_DIM}], got {proposals.shape}")
    g = proposals[:, -1]
    g = g[np.isfinite(g)]
    if g.size == 0:
        raise ValueError("gripper vote needs at least one proposal with a finite gripper value")
    close = g >= 0.0
    n_close, n_open = int(close.sum()), int((~close).sum())
    if n_close != n_open:
        win_close = n_close > n_open
    else:
        win_close = float(g.mean()) >= 0.0
    winners = g[close] if win_close else g[~close]
    value = float(np.clip(winners.mean(), -1.0, 1.0))
    if win_close != (value >= 0.0):  # a mean of huge opposite values cannot flip the vote
        value = 1.0 if win_close else -1.0
    return value


def apply_gripper(candidates: np.ndarray, g: float) -> np.ndarray:
    """Every candidate carries the voted gripper value g (Algorithm 1), so that no two candidates' scores differ
    by the gripper alone. With N = 1 the vote is the proposal's own value: the base policy is reproduced."""
    out = np.array(candidates, dtype=np.float64, copy=True)
    out[:, -1] = g
    return out
