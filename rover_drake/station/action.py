"""The 7-D end-effector delta action and how it moves a target pose. Pure numpy: no pydrake here.

An action is `[dx, dy, dz, drx, dry, drz, g]`, normalized like CALVIN's relative actions: each of the six pose
components lies in [-1, 1] and scales to a world-frame step of at most `MAX_TRANSLATION_STEP` metres or
`MAX_ROTATION_STEP` radians (a rotation vector) per control tick. `g >= 0` closes the gripper, `g < 0` opens it.
"""

from __future__ import annotations

import numpy as np

from rover_drake.interfaces import (
    ACTION_DIM,
    GRIPPER_CLOSED_ONEHOT,
    GRIPPER_OPEN_ONEHOT,
    MAX_ROTATION_STEP,
    MAX_TRANSLATION_STEP,
    rotation_from_vector,
    rotation_to_vector,
)


def validate_action(action, name: str = "action") -> np.ndarray:
    """Returns `action` as a float64 array of shape (7,), clipped to [-1, 1].

    Raises ValueError, naming the problem and the expected form, for a wrong shape or a NaN/inf entry.
    """
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, a sequence of {ACTION_DIM} floats "
                         "[dx, dy, dz, drx, dry, drz, g]") from exc
    if a.shape != (ACTION_DIM,):
        raise ValueError(f"{name} has shape {a.shape}; expected ({ACTION_DIM},) = [dx, dy, dz, drx, dry, drz, g]")
    if not np.all(np.isfinite(a)):
        bad = [i for i in range(ACTION_DIM) if not np.isfinite(a[i])]
        raise ValueError(f"{name} has non-finite entries at indices {bad} ({a.tolist()}); "
                         "expected finite floats in [-1, 1]")
    return np.clip(a, -1.0, 1.0)


def action_to_delta(action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The world-frame translation (m) and rotation vector (rad) of one (validated, clipped) action."""
    a = np.asarray(action, dtype=np.float64)
    return a[:3] * MAX_TRANSLATION_STEP, a[3:6] * MAX_ROTATION_STEP


def apply_action(p: np.ndarray, R: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Moves the end-effector pose (p, R) in the world by one action: p + dp, exp(drot) @ R (about its own origin)."""
    dp, drot = action_to_delta(action)
    return np.asarray(p, dtype=np.float64) + dp, rotation_from_vector(drot) @ np.asarray(R, dtype=np.float64)


def gripper_closed(action: np.ndarray) -> bool:
    """True when the action commands the gripper closed (g >= 0)."""
    return bool(action[ACTION_DIM - 1] >= 0.0)


def gripper_onehot(closed: bool) -> np.ndarray:
    """[1, 0] open, [0, 1] closed."""
    return (GRIPPER_CLOSED_ONEHOT if closed else GRIPPER_OPEN_ONEHOT).copy()


def limit_lead(p_target: np.ndarray, R_target: np.ndarray, p_measured: np.ndarray, R_measured: np.ndarray,
               max_distance: float, max_angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Re-anchors a target that ran ahead of the measured pose by more than `max_distance` / `max_angle`.

    A target pushed into an obstacle (the table) would otherwise keep integrating away from the arm; it is pulled
    back onto the sphere (and rotation cone) of those radii around the measured pose, so it never winds up.
    """
    p_target = np.asarray(p_target, dtype=np.float64)
    R_target = np.asarray(R_target, dtype=np.float64)
    offset = p_target - p_measured
    dist = float(np.linalg.norm(offset))
    if dist > max_distance:
        p_target = p_measured + offset * (max_distance / dist)
    w = rotation_to_vector(R_target @ np.asarray(R_measured).T)
    angle = float(np.linalg.norm(w))
    if angle > max_angle:
        R_target = rotation_from_vector(w * (max_angle / angle)) @ R_measured
    return p_target, R_target
