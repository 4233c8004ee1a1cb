"""EndEffectorTarget: turns one 7-D action per control tick into the arm's end-effector target and finger targets."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from rover_drake.interfaces import ACTION_DIM
from rover_drake.station.action import (
    apply_action,
    gripper_closed,
    gripper_onehot,
    limit_lead,
    validate_action,
)
from rover_drake.station.lifetime import weak_callback

# Discrete state layout: target position (3), target rotation row-major (9), gripper closed flag, ticks applied.
_P, _R, _CLOSED, _TICKS, _STATE_SIZE = slice(0, 3), slice(3, 12), 12, 13, 14


class EndEffectorTarget(LeafSystem):
    """Holds the end-effector target pose X_WE (the tool-centre point in the world) and the gripper command.

    At each control tick k (t = k * control_period) the action on `action` moves the target by one step
    (`rover_drake.station.action.apply_action`) and sets the gripper command. The outputs are functions of the
    action at the tick itself, so an action read at tick t takes effect at t: at t the integrator downstream sees
    the new target even before this system's own discrete update has stored it.

    At Simulator initialization the target anchors on the measured pose (as the integrator does on the measured
    joints), so a task may set the arm's joints in the plant context before the episode starts.

    If the target leads the measured pose (from `body_poses`) by more than `max_lead_distance` / `max_lead_angle`,
    it is re-anchored onto that bound, so pushing into an obstacle never winds the target up. An unconnected
    `action` port holds the pose and the gripper command. A NaN/inf or wrong-size action raises ValueError at the
    tick; it never reaches the plant.

    Inputs: `action` (7), `body_poses` (the plant's body poses). Outputs: `X_WE_desired` (RigidTransform),
    `finger_desired_state` (10: two finger position targets, then eight zero desired velocities for the arm's
    joints and fingers), `gripper_onehot` (2: [1, 0] open, [0, 1] closed; the last command applied, so it does not
    depend on this tick's action).
    """

    __slots__ = ()  # collectable: see rover_drake.station.lifetime

    def __init__(self, tcp_body_index, X_BT: RigidTransform, X_WT_initial: RigidTransform, control_period: float,
                 max_lead_distance: float, max_lead_angle: float, finger_open: float, finger_closed: float,
                 initially_closed: bool = False, label: str = "arm"):
        super().__init__()
        self._label = label
        self._body_index = int(tcp_body_index)
        self._X_BT = RigidTransform(X_BT)
        self._period = float(control_period)
        self._max_lead = (float(max_lead_distance), float(max_lead_angle))
        self._fingers = (float(finger_open), float(finger_closed))

        self._action = self.DeclareVectorInputPort("action", ACTION_DIM)
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))

        x0 = np.zeros(_STATE_SIZE)
        x0[_P] = X_WT_initial.translation()
        x0[_R] = X_WT_initial.rotation().matrix().reshape(-1)
        x0[_CLOSED] = 1.0 if initially_closed else 0.0
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, weak_callback(self._update))
        # At Simulator initialization, anchor on the arm's actual pose (a task may have moved the joints).
        self.DeclareInitializationDiscreteUpdateEvent(weak_callback(self._anchor_on_measured))

        deps = {self.time_ticket(), self.xd_ticket(), self.all_input_ports_ticket()}
        self.DeclareAbstractOutputPort("X_WE_desired", lambda: AbstractValue.Make(RigidTransform()),
                                       weak_callback(self._calc_pose), prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("finger_desired_state", 10, weak_callback(self._calc_fingers),
                                     prerequisites_of_calc=deps)
        # The one-hot is the last command already applied ("closed = last command was close"), so an observation
        # built from it has no direct feedthrough from this tick's action (no algebraic loop through a policy).
        self.DeclareVectorOutputPort("gripper_onehot", 2, weak_callback(self._calc_onehot),
                                     prerequisites_of_calc={self.xd_ticket()})

    # -- the tick ---------------------------------------------------------------------------------------------
    def _tick_due(self, context, x) -> bool:
        # Tick k is due from t = k * period until the update at that time has counted it.
        return context.get_time() >= x[_TICKS] * self._period - 1e-9 * max(1.0, context.get_time())

    def _stepped(self, context, x):
        """The state after applying the action at this tick (or the stored one between ticks)."""
        if not self._tick_due(context, x):
            return x
        y = x.copy()
        y[_TICKS] = np.floor(context.get_time() / self._period + 1e-6) + 1.0
        if not self._action.HasValue(context):
            return y  # unconnected: hold the pose and the gripper command
        action = validate_action(self._action.Eval(context), name=f"{self._label} action")
        p, R = apply_action(x[_P], x[_R].reshape(3, 3), action)
        X_WB = self._poses.Eval(context)[self._body_index]
        X_WT = X_WB @ self._X_BT
        p, R = limit_lead(p, R, X_WT.translation(), X_WT.rotation().matrix(), *self._max_lead)
        # Re-orthonormalize: many small rotations accumulate round-off.
        u, _, vt = np.linalg.svd(R)
        R = u @ vt
        y[_P], y[_R] = p, R.reshape(-1)
        y[_CLOSED] = 1.0 if gripper_closed(action) else 0.0
        return y

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        discrete_state.get_mutable_vector(self._state).SetFromVector(self._stepped(context, x))

    def _anchor_on_measured(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value().copy()
        X_WT = self._poses.Eval(context)[self._body_index] @ self._X_BT
        x[_P] = X_WT.translation()
        x[_R] = X_WT.rotation().matrix().reshape(-1)
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    # -- outputs ----------------------------------------------------------------------------------------------
    def _current(self, context):
        return self._stepped(context, context.get_discrete_state(self._state).get_value())

    def _calc_pose(self, context, output):
        y = self._current(context)
        output.set_value(RigidTransform(RotationMatrix(y[_R].reshape(3, 3)), y[_P]))

    def _calc_fingers(self, context, output: BasicVector):
        y = self._current(context)
        q = self._fingers[1] if y[_CLOSED] > 0.5 else self._fingers[0]
        value = np.zeros(10)
        value[:2] = q
        output.SetFromVector(value)

    def _calc_onehot(self, context, output: BasicVector):
        stored = context.get_discrete_state(self._state).get_value()
        output.SetFromVector(gripper_onehot(stored[_CLOSED] > 0.5))

    # -- helpers for resets -----------------------------------------------------------------------------------
    def set_target(self, context, X_WT: RigidTransform, closed: bool | None = None) -> None:
        """Re-anchors the stored target (e.g. after a reset of the arm's joints); keeps the tick count."""
        x = context.get_discrete_state(self._state).get_value().copy()
        x[_P] = X_WT.translation()
        x[_R] = X_WT.rotation().matrix().reshape(-1)
        if closed is not None:
            x[_CLOSED] = 1.0 if closed else 0.0
        context.SetDiscreteState(int(self._state), x)
