"""ArmStateReporter: one arm's observation vectors (end-effector pose + gripper, joint state, finger width)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import BasicVector, LeafSystem

from rover_drake.station.lifetime import weak_callback


class ArmStateReporter(LeafSystem):
    """Reads the plant and the arm's gripper command; writes what policies see of one arm.

    Inputs: `body_poses` (the plant's), `instance_state` (the arm instance's [q, v]), `gripper_onehot` (2).
    Outputs: `state` (8: tool-centre point xyz in the world (m), roll-pitch-yaw (rad), one-hot gripper),
    `joint_state` (12: the six arm joints' q then v), `gripper_width` (1: the gap between the finger pads, m).
    """

    __slots__ = ()  # collectable: see rover_drake.station.lifetime

    def __init__(self, tcp_body_index, X_BT: RigidTransform, arm_q_indices, arm_v_indices, finger_q_indices,
                 instance_state_size: int):
        super().__init__()
        self._body_index = int(tcp_body_index)
        self._X_BT = RigidTransform(X_BT)
        self._q = np.asarray(arm_q_indices, dtype=int)
        self._v = np.asarray(arm_v_indices, dtype=int)
        self._fingers = np.asarray(finger_q_indices, dtype=int)
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._instance_state = self.DeclareVectorInputPort("instance_state", instance_state_size)
        self._onehot = self.DeclareVectorInputPort("gripper_onehot", 2)
        self.DeclareVectorOutputPort("state", 8, weak_callback(self._calc_state))
        self.DeclareVectorOutputPort("joint_state", 2 * len(self._q), weak_callback(self._calc_joint_state))
        self.DeclareVectorOutputPort("gripper_width", 1, weak_callback(self._calc_width))

    def _calc_state(self, context, output: BasicVector):
        X_WT = self._poses.Eval(context)[self._body_index] @ self._X_BT
        rpy = RollPitchYaw(X_WT.rotation()).vector()
        output.SetFromVector(np.concatenate([X_WT.translation(), rpy, self._onehot.Eval(context)]))

    def _calc_joint_state(self, context, output: BasicVector):
        x = self._instance_state.Eval(context)
        output.SetFromVector(np.concatenate([x[self._q], x[self._v]]))

    def _calc_width(self, context, output: BasicVector):
        x = self._instance_state.Eval(context)
        output.SetFromVector([float(np.sum(x[self._fingers]))])
