"""The base-policy protocol (docs/interfaces.md) and a validator for what a policy returns."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from rover_drake.interfaces import ACTION_DIM

FRAMES = ("world", "local")


@runtime_checkable
class BasePolicy(Protocol):
    """What RoVer needs from a frozen base policy.

    `predict_action(obs, n, rng)` returns n stochastic proposals for one observation dict: `[n, 7]` when
    `chunk_length == 1`, else `[n, chunk_length, 7]`. `frame` says whether the pose deltas are in the world frame
    or in the end effector's own frame ("local", Dita-style), which RoVer converts to world before expansion.
    """

    frame: str
    chunk_length: int

    def predict_action(self, obs: dict[str, Any], n: int, rng: np.random.Generator) -> np.ndarray: ...


def check_policy(policy: Any) -> None:
    """Raise ValueError naming what is missing when `policy` does not follow the protocol."""
    if not callable(getattr(policy, "predict_action", None)):
        raise ValueError(f"{type(policy).__name__} is not a base policy: it needs predict_action(obs, n, rng)")
    frame = getattr(policy, "frame", None)
    if frame not in FRAMES:
        raise ValueError(f"policy.frame must be one of {FRAMES}, got {frame!r}")
    T = getattr(policy, "chunk_length", None)
    if not isinstance(T, (int, np.integer)) or T < 1:
        raise ValueError(f"policy.chunk_length must be an integer >= 1, got {T!r}")


def as_chunks(actions: Any, n: int, chunk_length: int) -> np.ndarray:
    """Check a policy's output shape and return it as float64 `[n, T, 7]` (T = 1 for single actions).

    Only the shape is checked here: NaN/inf values pass so that the selector can drop and count them.
    """
    a = np.asarray(actions, dtype=np.float64)
    expected = f"[{n}, {ACTION_DIM}]" if chunk_length == 1 else f"[{n}, {chunk_length}, {ACTION_DIM}]"
    if chunk_length == 1 and a.shape == (n, ACTION_DIM):
        return a[:, None, :]
    if a.shape == (n, chunk_length, ACTION_DIM):
        return a
    raise ValueError(f"policy returned proposals of shape {a.shape}; expected {expected} (n={n}, "
                     f"chunk_length={chunk_length})")
