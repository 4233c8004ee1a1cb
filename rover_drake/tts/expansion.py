"""Candidate expansion around policy proposals: direction-guided cone sampling and Gaussian expansion.

Pure numpy. Noise goes into the 6-D pose only; the gripper component is copied from the parent proposal.
"""

from __future__ import annotations

import numpy as np

from rover_drake.interfaces import ACTION_DIM, POSE_DIM


def split_budget(num_expansions: int, num_proposals: int) -> np.ndarray:
    """How many expansions each proposal gets: M // N each, and the first M % N proposals one more.

    The remainder goes to the first proposals (the policy's sample order carries no meaning, so this is as fair
    as any rule and deterministic). Returns an int array of length N that sums to M.
    """
    if num_proposals < 1:
        raise ValueError(f"num_proposals must be >= 1, got {num_proposals}")
    if num_expansions < 0:
        raise ValueError(f"num_expansions must be >= 0, got {num_expansions}")
    base, rem = divmod(int(num_expansions), int(num_proposals))
    counts = np.full(int(num_proposals), base, dtype=np.int64)
    counts[:rem] += 1
    return counts


def _unit_or_none(u: np.ndarray) -> np.ndarray | None:
    """u / |u|, or None when u cannot orient a cone (non-finite, or zero). Scaled by max |u_i| first, so that a
    huge but finite direction (1e300) does not overflow the norm."""
    u = np.asarray(u, dtype=np.float64)
    if not np.all(np.isfinite(u)):
        return None
    top = float(np.max(np.abs(u))) if u.size else 0.0
    if top < 1e-300:
        return None
    v = u / top
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else None


def _unit(u: np.ndarray, name: str) -> np.ndarray:
    u = np.asarray(u, dtype=np.float64)
    if u.shape != (POSE_DIM,):
        raise ValueError(f"{name} must have shape ({POSE_DIM},), got {u.shape}")
    unit = _unit_or_none(u)
    if unit is None:
        raise ValueError(f"{name} must be a finite non-zero direction, got {u}")
    return unit


def cone_sample(u: np.ndarray, k: int, alpha: float, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """k perturbations eps in R^6 within angle alpha of the direction u (Algorithm 1, expansion step).

    v ~ N(0, I6); p = v - (v.u)u, normalized; theta ~ U(0, alpha); m ~ |N(0, sigma^2)|;
    eps = m (cos(theta) u + sin(theta) p). Since p is a unit vector orthogonal to u, the angle between eps and u is
    exactly theta and ||eps|| = m.
    """
    u = _unit(u, "direction u")
    if k <= 0:
        return np.zeros((0, POSE_DIM))
    v = rng.standard_normal((k, POSE_DIM))
    p = v - (v @ u)[:, None] * u[None, :]
    norms = np.linalg.norm(p, axis=1)
    # v parallel to u has probability zero; resample defensively rather than divide by ~0.
    while np.any(norms < 1e-12):
        bad = norms < 1e-12
        v = rng.standard_normal((int(bad.sum()), POSE_DIM))
        p[bad] = v - (v @ u)[:, None] * u[None, :]
        norms = np.linalg.norm(p, axis=1)
    p /= norms[:, None]
    theta = rng.uniform(0.0, alpha, size=k)
    m = np.abs(rng.normal(0.0, sigma, size=k))
    return m[:, None] * (np.cos(theta)[:, None] * u[None, :] + np.sin(theta)[:, None] * p)


def gaussian_sample(k: int, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """k perturbations from N(0, sigma^2 I6): the paper's unguided (random) expansion."""
    if k <= 0:
        return np.zeros((0, POSE_DIM))
    return rng.normal(0.0, sigma, size=(k, POSE_DIM))


def expand_proposals(
    proposals: np.ndarray,
    counts: np.ndarray,
    rng: np.random.Generator,
    *,
    mode: str,
    sigma: float,
    alpha: float = 0.0,
    directions: np.ndarray | None = None,
    clip: bool = True,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Expand each proposal j into counts[j] candidates by adding pose noise.

    Args:
        proposals: [N, 7] world-frame actions.
        counts: [N] expansions per proposal (see `split_budget`).
        mode: "dg" uses `directions` [N, 6] (the PRM's direction at each proposal) with cone sampling;
            "random" uses Gaussian noise and ignores directions. A direction that is non-finite or zero cannot
            orient a cone, so that proposal falls back to Gaussian expansion (counted in the third return value).
        clip: clip the expanded pose to [-1, 1].
    Returns:
        (expansions [sum(counts), 7], parent index [sum(counts)], proposals whose direction was unusable).
    """
    proposals = np.asarray(proposals, dtype=np.float64)
    if proposals.ndim != 2 or proposals.shape[1] != ACTION_DIM:
        raise ValueError(f"proposals must have shape [N, {ACTION_DIM}], got {proposals.shape}")
    counts = np.asarray(counts, dtype=np.int64)
    if counts.shape != (proposals.shape[0],) or np.any(counts < 0):
        raise ValueError(f"counts must be {proposals.shape[0]} non-negative integers, got {counts}")
    if mode == "dg":
        if directions is None:
            raise ValueError("mode 'dg' needs the PRM directions at the proposals, shape [N, 6]")
        directions = np.asarray(directions, dtype=np.float64)
        if directions.shape != (proposals.shape[0], POSE_DIM):
            raise ValueError(f"directions must have shape [{proposals.shape[0]}, {POSE_DIM}], got {directions.shape}")
    elif mode != "random":
        raise ValueError(f"mode must be 'dg' or 'random', got {mode!r}")

    out, parents, bad_dirs = [], [], 0
    for j, k in enumerate(counts):
        if k == 0:
            continue
        usable = mode == "dg" and _unit_or_none(directions[j]) is not None
        if mode == "dg" and not usable:
            bad_dirs += 1
        if usable:
            eps = cone_sample(directions[j], int(k), alpha, sigma, rng)
        else:
            eps = gaussian_sample(int(k), sigma, rng)
        cand = np.repeat(proposals[j : j + 1], int(k), axis=0)
        cand[:, :POSE_DIM] += eps
        if clip:
            cand[:, :POSE_DIM] = np.clip(cand[:, :POSE_DIM], -1.0, 1.0)
        out.append(cand)
        parents.append(np.full(int(k), j, dtype=np.int64))
    if not out:
        return np.zeros((0, ACTION_DIM)), np.zeros(0, dtype=np.int64), bad_dirs
    return np.concatenate(out), np.concatenate(parents), bad_dirs
