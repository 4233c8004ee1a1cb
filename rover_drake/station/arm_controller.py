"""The per-arm controller: EndEffectorTarget -> DifferentialInverseKinematicsIntegrator -> PD joint targets.

A small Diagram per arm. Its differential IK runs on an arm-only controller plant (fingers welded open, the base
welded where the station mounts it), so its world frame is the station's world frame.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsIntegrator,
    DifferentialInverseKinematicsParameters,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Multiplexer

from rover_drake.station.ee_target import EndEffectorTarget
from rover_drake.station.parsing import make_parser

ARM_JOINTS = tuple(f"j{i}" for i in range(1, 7))
FINGER_JOINTS = ("left_finger_joint", "right_finger_joint")
TCP_FRAME = "tcp"


def make_controller_plant(arm_url: str, X_W_base: RigidTransform, q0, finger_gap: float) -> MultibodyPlant:
    """The arm alone, fingers welded at `finger_gap`, base welded at X_W_base; default joint positions q0."""
    plant = MultibodyPlant(0.0)
    (arm,) = make_parser(plant).AddModelsFromUrl(arm_url)
    for name, sign in zip(FINGER_JOINTS, (1.0, -1.0)):
        joint = plant.GetJointByName(name, arm)
        plant.RemoveJointActuator(plant.GetJointActuatorByName(name, arm))
        parent, child = joint.frame_on_parent(), joint.frame_on_child()
        plant.RemoveJoint(joint)
        plant.WeldFrames(parent, child, RigidTransform([sign * finger_gap, 0.0, 0.0]))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm), X_W_base)
    plant.Finalize()
    for name, q in zip(ARM_JOINTS, q0):
        plant.GetJointByName(name, arm).set_default_angle(float(q))
    return plant


def make_diff_ik_parameters(plant: MultibodyPlant, time_step: float, q0) -> DifferentialInverseKinematicsParameters:
    """Joint position and velocity limits from the plant (the SDF's), nominal posture q0."""
    nq, nv = plant.num_positions(), plant.num_velocities()
    params = DifferentialInverseKinematicsParameters(nq, nv)
    params.set_time_step(time_step)
    params.set_joint_position_limits((plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()))
    params.set_joint_velocity_limits((plant.GetVelocityLowerLimits(), plant.GetVelocityUpperLimits()))
    params.set_nominal_joint_position(np.asarray(q0, dtype=float))
    return params


def build_arm_controller(name: str, arm_url: str, X_W_base: RigidTransform, q0, tcp_body_index, X_BT: RigidTransform,
                         control_period: float, ik_time_step: float, max_lead_distance: float,
                         max_lead_angle: float, finger_open: float, finger_closed: float,
                         initially_closed: bool) -> Diagram:
    """One arm's controller Diagram.

    Inputs: `action` (7), `body_poses` (the station plant's), `robot_state` (12: the arm's measured q, v).
    Outputs: `desired_state` (16: the arm instance's PD
    targets [q j1..j6, q fingers, v = 0]), `gripper_onehot` (2). Subsystems: `ee_target` (EndEffectorTarget),
    `diff_ik` (DifferentialInverseKinematicsIntegrator).
    """
    controller_plant = make_controller_plant(arm_url, X_W_base, q0, finger_open)
    tcp = controller_plant.GetFrameByName(TCP_FRAME)
    X_WT0 = controller_plant.CalcRelativeTransform(controller_plant.CreateDefaultContext(),
                                                   controller_plant.world_frame(), tcp)
    builder = DiagramBuilder()
    target = builder.AddNamedSystem("ee_target", EndEffectorTarget(
        tcp_body_index, X_BT, X_WT0, control_period, max_lead_distance, max_lead_angle, finger_open, finger_closed,
        initially_closed, label=f"{name.removesuffix('_controller')} arm"))
    params = make_diff_ik_parameters(controller_plant, ik_time_step, q0)
    diff_ik = builder.AddNamedSystem("diff_ik", DifferentialInverseKinematicsIntegrator(
        controller_plant, tcp, ik_time_step, params))
    mux = builder.AddNamedSystem("desired_state_mux", Multiplexer([len(ARM_JOINTS), 10]))
    builder.Connect(target.GetOutputPort("X_WE_desired"), diff_ik.GetInputPort("X_AE_desired"))
    builder.Connect(diff_ik.GetOutputPort("joint_positions"), mux.get_input_port(0))
    builder.Connect(target.GetOutputPort("finger_desired_state"), mux.get_input_port(1))
    builder.ExportInput(target.GetInputPort("action"), "action")
    builder.ExportInput(target.GetInputPort("body_poses"), "body_poses")
    # Connected, it initializes the integrator on the measured joints at Simulator initialization.
    builder.ExportInput(diff_ik.GetInputPort("robot_state"), "robot_state")
    builder.ExportOutput(mux.get_output_port(), "desired_state")
    builder.ExportOutput(target.GetOutputPort("gripper_onehot"), "gripper_onehot")
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram
