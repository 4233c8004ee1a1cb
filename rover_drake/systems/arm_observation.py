"""ArmObservation: the right arm's 8-D observed state without a path from this tick's action."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import BasicVector, LeafSystem

from rover_drake.station.lifetime import weak_callback


class ArmObservation(LeafSystem):
    """[x, y, z, roll, pitch, yaw, open, closed] of the tool-centre point, like the station's `right.state`.

    The loop builder uses it only when the station's `right.state` is direct-feedthrough from `right.action` (its
    gripper one-hot then shows the action being chosen, which makes the closed loop an algebraic loop). Here the
    one-hot comes from the selector's last executed command instead, which is what the observation means
    ("closed = last command was close"), and the pose from the plant's body poses.

    Inputs: `body_poses` (the plant's), `gripper_onehot` (2). Output: `state` (8).
    """

    __slots__ = ()  # see station/lifetime.py: keeps the diagram collectable

    def __init__(self, tcp_body_index, X_BT: RigidTransform) -> None:
        super().__init__()
        self._body = int(tcp_body_index)
        self._X_BT = RigidTransform(X_BT)
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._onehot = self.DeclareVectorInputPort("gripper_onehot", 2)
        self.DeclareVectorOutputPort("state", 8, weak_callback(self._calc))

    def _calc(self, context, output: BasicVector) -> None:
        X_WT = self._poses.Eval(context)[self._body] @ self._X_BT
        rpy = RollPitchYaw(X_WT.rotation()).vector()
        output.SetFromVector(np.concatenate([X_WT.translation(), rpy, self._onehot.Eval(context)]))
