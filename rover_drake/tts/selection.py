"""Selection: the argmax of the PRM rewards over finite candidates, with counted fallbacks."""

from __future__ import annotations

import numpy as np

FALLBACK_NONE = "none"
FALLBACK_BEST_FINITE = "best_finite"  # some rewards were NaN/inf: argmax over the finite ones
FALLBACK_FIRST_PROPOSAL = "first_finite_proposal"  # no finite reward: the first finite proposal executes


def select_best(rewards: np.ndarray, first_proposal: int = 0) -> tuple[int, str]:
    """Index of the best candidate and which fallback, if any, picked it.

    Non-finite rewards are ignored; ties go to the lowest index (the proposals come first, so a tie keeps the
    policy's own action). With no finite reward at all, `first_proposal` (the first finite proposal) is chosen.
    """
    r = np.asarray(rewards, dtype=np.float64).reshape(-1)
    if r.size == 0:
        raise ValueError("select_best needs at least one reward")
    finite = np.isfinite(r)
    if not finite.any():
        return int(first_proposal), FALLBACK_FIRST_PROPOSAL
    idx = int(np.argmax(np.where(finite, r, -np.inf)))
    return idx, (FALLBACK_NONE if finite.all() else FALLBACK_BEST_FINITE)
