"""Scoring candidates by their distance to a steered target (pure numpy, no Drake, no torch).

A verifier that estimates the expert's action `e` (the locator verifier, `verifiers/locator/modeling_locator.py`) ranks the
tick's candidates by their distance to a target that starts at the proposals' mean `m` (consensus) and moves a
share `gain` of the way from m to e in x, y only, where the verifier sees what the policy's encoders miss; z and
the rotation stay at the policy's mean, which it already gets right. The agreement gate leaves the mean alone
where the policy already heads where the verifier says (both move in x, y, their directions within `agree_cos`):
there the verifier can only add its own error.
"""

from __future__ import annotations

import numpy as np

from rover_drake.interfaces import POSE_DIM

STEERED_DIMS = slice(0, 2)  # x, y: the dims the verifier corrects


def steered_target(mean: np.ndarray, estimate: np.ndarray, gain: float = 1.0, agree_cos: float | None = None,
                   min_move: float = 0.2) -> tuple[np.ndarray, float]:
    """(target pose [6], the share of the x, y correction applied) from the proposals' mean pose m [6] and the
    verifier's estimate e [6] (normalized action units).

    target = m, with x, y moved to m_xy + w (e_xy - m_xy), w = gain; w = 0 when `agree_cos` is given and both
    |m_xy| and |e_xy| are at least `min_move` with cos(m_xy, e_xy) >= agree_cos.
    """
    m = np.asarray(mean, dtype=np.float64).reshape(-1)[:POSE_DIM]
    e = np.asarray(estimate, dtype=np.float64).reshape(-1)[:POSE_DIM]
    if m.shape != (POSE_DIM,) or e.shape != (POSE_DIM,):
        raise ValueError(f"mean and estimate must hold a {POSE_DIM}-D pose, got {np.shape(mean)} and "
                         f"{np.shape(estimate)}")
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(e))):
        raise FloatingPointError("steered_target: the mean or the estimate is not finite")
    w = float(gain)
    if agree_cos is not None:
        mx, ex = m[STEERED_DIMS], e[STEERED_DIMS]
        nm, ne = float(np.linalg.norm(mx)), float(np.linalg.norm(ex))
        if min(nm, ne) >= min_move and float(mx @ ex) >= agree_cos * nm * ne:
            w = 0.0
    t = m.copy()
    t[STEERED_DIMS] = m[STEERED_DIMS] + w * (e[STEERED_DIMS] - m[STEERED_DIMS])
    return t, w


def target_scores(target: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rewards [K], directions [K, 6]) of candidates [K, 7] against a target pose [6]: the reward is minus the
    6-D pose distance, the direction the unit vector from the candidate to the target (zero at the target), which
    direction-guided expansion reads."""
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] < POSE_DIM:
        raise ValueError(f"actions must have shape [K, 7], got {a.shape}")
    d = np.asarray(target, dtype=np.float64).reshape(1, POSE_DIM) - a[:, :POSE_DIM]
    n = np.linalg.norm(d, axis=1)
    return -n, d / np.maximum(n, 1e-9)[:, None]
