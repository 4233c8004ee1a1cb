"""Frame conversion for local-frame policies (Dita-style): end-effector-frame deltas <-> world-frame deltas.

Convention (docs/interfaces.md): a world action applies p_new = p + dp_W and R_new = exp(dr_W) R_WE. A local
(end-effector-frame) action means p_new = p + R_WE dp_E and R_new = R_WE exp(dr_E). Since
R exp(dr_E) R^T = exp(R dr_E), both agree when dp_W = R_WE dp_E and dr_W = R_WE dr_E: the translation and the
rotation-vector parts are each rotated by R_WE; the gripper is unchanged. Both parts are in normalized units that
share one scale per part, so rotating them keeps their meaning; a rotated component can leave [-1, 1] (the station
clips it then, so a policy that saturates diagonally is limited per axis).
"""

from __future__ import annotations

import numpy as np

from rover_drake.interfaces import ACTION_DIM, rpy_to_matrix


def _check(actions: np.ndarray) -> np.ndarray:
    a = np.asarray(actions, dtype=np.float64)
    if a.shape[-1] != ACTION_DIM:
        raise ValueError(f"actions must end in a dimension of {ACTION_DIM}, got shape {a.shape}")
    return a


def local_to_world(actions: np.ndarray, R_WE: np.ndarray) -> np.ndarray:
    """Rotate the translation and rotation deltas of [..., 7] end-effector-frame actions into the world frame."""
    a = _check(actions)
    R = np.asarray(R_WE, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"R_WE must be a 3x3 rotation matrix, got shape {R.shape}")
    out = a.copy()
    out[..., 0:3] = a[..., 0:3] @ R.T
    out[..., 3:6] = a[..., 3:6] @ R.T
    return out


def world_to_local(actions: np.ndarray, R_WE: np.ndarray) -> np.ndarray:
    """The inverse of `local_to_world`: rotate world deltas by R_WE^T."""
    return local_to_world(actions, np.asarray(R_WE, dtype=np.float64).T)


def state_rotation(state: np.ndarray) -> np.ndarray:
    """R_WE from the 8-D arm state [x, y, z, roll, pitch, yaw, open, closed]."""
    s = np.asarray(state, dtype=np.float64).reshape(-1)
    if s.shape[0] < 6 or not np.all(np.isfinite(s[3:6])):
        raise ValueError(f"state must be the 8-D arm state with a finite roll-pitch-yaw, got {s}")
    return rpy_to_matrix(s[3:6])
