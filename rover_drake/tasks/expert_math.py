"""Geometry the scripted experts share: servoing the tool-centre point toward a target, grasp yaws, funnels.

Pure numpy, no Drake. The tool-centre point's orientation convention is the station's: roll-pitch-yaw (0, 0, 0)
is the gripper pointing straight down with the fingers closing along world y, and a top-down gripper turned by
`yaw` about world z is Rz(yaw). The experts only ever ask for such top-down orientations.
"""

from __future__ import annotations

import math

import numpy as np

from rover_drake.interfaces import MAX_ROTATION_STEP, MAX_TRANSLATION_STEP, rotation_to_vector, rpy_to_matrix

# Fingertips reach this far below the tool-centre point (models/robot/make_arm_sdf.py: finger 0.065 m from
# gripper +0.05, tcp at gripper +0.09).
FINGERTIP_BELOW_TCP = 0.025


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrap_angle(a: float) -> float:
    """a wrapped into (-pi, pi]."""
    return float(math.pi - (math.pi - a) % (2 * math.pi))


# The top-down yaws the experts use: the wrist's last joint (j6, limits +-3.05 rad) sits at about 1.7 rad at yaw 0
# and turns opposite to the yaw, so yaws below about -1.3 rad (less the shoulder's turn) run it into its limit.
# Any window pi long holds one of the two finger-symmetric yaws of every grasp.
YAW_WINDOW = (-0.5, math.pi - 0.5)


def grasp_yaw(object_yaw: float, symmetry: float, current_yaw: float, window=YAW_WINDOW) -> float:
    """The top-down gripper yaw, in `window`, that closes the fingers along the object's x axis.

    Fingers close along the gripper's y axis, so yaw = object_yaw - pi/2, modulo the object's yaw `symmetry`
    (0 for a round object: any yaw) and modulo pi (the two fingers are alike). Among those in the window, the
    one nearest `current_yaw`, so the wrist turns as little as possible.
    """
    lo, hi = window
    if symmetry <= 0:
        return float(np.clip(current_yaw, lo, hi))
    base = object_yaw - math.pi / 2
    cands = np.array([base + k * symmetry + m * math.pi for k in range(-8, 9) for m in range(-3, 4)])
    cands = cands[(cands >= lo) & (cands < hi)]
    return float(cands[np.argmin(np.abs(cands - current_yaw))])


def yaw_error(ee_rpy, target_yaw: float) -> float:
    """The angle (rad) between the current tcp orientation and the top-down one at target_yaw."""
    return float(np.linalg.norm(rotation_to_vector(rot_z(target_yaw) @ rpy_to_matrix(ee_rpy).T)))


def servo_action(ee_pos, ee_rpy, target_pos, target_yaw: float, close: bool, gain: float = 1.0) -> np.ndarray:
    """The 7-D action that moves the tcp toward (target_pos, top-down at target_yaw) at the allowed speed.

    The translation and the rotation are each scaled as a vector (not clipped per component), so the tcp moves
    in a straight line toward the target.
    """
    d = (np.asarray(target_pos, dtype=np.float64) - np.asarray(ee_pos, dtype=np.float64)) * gain
    a_t = d / MAX_TRANSLATION_STEP
    w = rotation_to_vector(rot_z(target_yaw) @ rpy_to_matrix(ee_rpy).T) * gain
    a_r = w / MAX_ROTATION_STEP
    for v in (a_t, a_r):
        m = float(np.max(np.abs(v)))
        if m > 1.0:
            v /= m
    return np.concatenate([a_t, a_r, [1.0 if close else -1.0]])


def funnel_height(base_z: float, xy_error: float, yaw_err: float, top_z: float, tol: float = 0.004,
                  slope: float = 2.0, yaw_slope: float = 0.3) -> float:
    """The tcp height of a descent funnel: base_z when aligned, rising with the xy and yaw errors up to top_z.

    A continuous function of the errors, so an expert that follows it needs no phase memory: it descends while
    it is aligned and backs up when pushed off, without chattering between two modes.
    """
    rise = slope * max(0.0, xy_error - tol) + yaw_slope * max(0.0, yaw_err - 0.03)
    return float(min(top_z, base_z + rise))


def funnel_xy(p, goal_xy, z_goal: float, dist: float, rise_first: bool = True) -> np.ndarray:
    """The xy the tcp heads for on a funnel toward `goal_xy` (`dist` away in xy, funnel height `z_goal`).

    With `rise_first` (how the experts execute), a tcp low (3 cm below the funnel) and far (2 cm or more) rises in
    place first, so it does not sweep across the table. False heads for the goal while rising: as a label at states
    a policy reached it says where to go, where the rise-first action says only "up".
    """
    if rise_first and p[2] <= z_goal - 0.03 and dist >= 0.02:
        return np.asarray(p[:2], dtype=float)
    return np.asarray(goal_xy, dtype=float)
