"""The shared vocabulary of docs/interfaces.md: action, state and camera constants, the observation dict and its
keys, the control period, and the rotation helpers. Pure numpy: no Drake, no torch; every other module imports
these names from here instead of defining its own.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

# ---- actions: [dx, dy, dz, drx, dry, drz, g], normalized like CALVIN's relative actions ----
ACTION_DIM = 7
POSE_DIM = 6  # the pose-delta part; expansion noise and refinement directions live here, never on the gripper
MAX_TRANSLATION_STEP = 0.02  # metres per control tick at |d| = 1
MAX_ROTATION_STEP = 0.1  # radians (rotation vector) per control tick at |d| = 1
CONTROL_PERIOD = 0.1  # seconds: 10 Hz control ticks

# ---- the arm state: [x, y, z, roll, pitch, yaw, gripper_open, gripper_closed] ----
STATE_DIM = 8
GRIPPER_OPEN_ONEHOT = np.array([1.0, 0.0])
GRIPPER_CLOSED_ONEHOT = np.array([0.0, 1.0])

# ---- the observation dict ----
CAMERAS = ("overhead", "wrist")  # RGB uint8 [H, W, 3]; also the observation keys of the images
OBS_STATE = "state"
OBS_INSTRUCTION = "instruction"
OBS_TIME = "time"
OBS_PRIVILEGED = "privileged"  # scripted experts only: object states, the scene, the finger gap
OBS_KEYS = (*CAMERAS, OBS_STATE, OBS_INSTRUCTION, OBS_TIME)  # what every observation holds


def make_observation(images: Mapping[str, Any] | None, state, instruction: str, time: float,
                     privileged: dict | None = None) -> dict:
    """The observation dict of docs/interfaces.md; the one place it is assembled.

    `images` maps each camera name to an RGB uint8 [H, W, 3] array (None: an observation without images, for
    scripted experts run without rendering); `state` is the 8-D arm state. `privileged` is added only when given
    (scripted experts read it; learned policies and the PRM never do).
    """
    obs: dict[str, Any] = {}
    for cam in (CAMERAS if images is not None else ()):
        if cam not in images:
            raise ValueError(f"observation needs the {cam!r} image; got cameras {sorted(images)}")
        img = np.asarray(images[cam])
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"{cam} must be an RGB uint8 image [H, W, 3], got {img.dtype} {img.shape}")
        obs[cam] = img
    s = np.asarray(state, dtype=np.float32).reshape(-1)
    if s.shape != (STATE_DIM,):
        raise ValueError(f"state must have {STATE_DIM} entries [x, y, z, roll, pitch, yaw, open, closed], "
                         f"got shape {np.shape(state)}")
    if not isinstance(instruction, str):
        raise ValueError(f"instruction must be a str, got {type(instruction).__name__}")
    obs[OBS_STATE] = s
    obs[OBS_INSTRUCTION] = instruction
    obs[OBS_TIME] = float(time)
    if privileged is not None:
        obs[OBS_PRIVILEGED] = privileged
    return obs


# ---- rotations (Drake's conventions, without Drake) ----
def rpy_to_matrix(rpy) -> np.ndarray:
    """R from roll-pitch-yaw, Drake's RollPitchYaw convention: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in np.asarray(rpy, dtype=np.float64).reshape(3))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def rotation_from_vector(rotvec: np.ndarray) -> np.ndarray:
    """exp([w]x): the 3x3 rotation matrix of a rotation vector (Rodrigues' formula)."""
    w = np.asarray(rotvec, dtype=np.float64)
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    k = w / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def rotation_to_vector(R: np.ndarray) -> np.ndarray:
    """log(R) as a rotation vector (the inverse of `rotation_from_vector`), angle in [0, pi]."""
    R = np.asarray(R, dtype=np.float64)
    cos_angle = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos_angle))
    if angle < 1e-9:
        return np.zeros(3)
    if np.pi - angle < 1e-6:
        # Near pi the skew part vanishes; take the axis from the symmetric part.
        M = (R + np.eye(3)) / 2.0
        axis = M[:, int(np.argmax(np.diag(M)))]
        return angle * axis / np.linalg.norm(axis)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2.0 * np.sin(angle))
    return angle * w


def to_numpy(x, dtype=np.float64) -> np.ndarray:
    """A torch tensor (on any device) or array-like as a numpy array; the one torch-to-numpy conversion."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=dtype)
