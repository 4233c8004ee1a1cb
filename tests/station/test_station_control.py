"""The station diagram: ports, differential-IK tracking of actions, holding, re-anchoring, bad input."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import ContactResults
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import PortDataType
from pydrake.systems.sensors import ImageRgba8U

from rover_drake.station import build_station, fix_action, get_plant, load_scenario, set_arm_positions
from rover_drake.station.action import MAX_ROTATION_STEP, MAX_TRANSLATION_STEP

from station_helpers import Stepper

ZERO = np.array([0, 0, 0, 0, 0, 0, -1.0])


@pytest.fixture(scope="module")
def station():
    return build_station(load_scenario())


def fresh(station):
    simulator = Simulator(station)
    simulator.Initialize()
    return Stepper(station, simulator)


def test_exported_ports(station):
    vectors_in = {"right.action": 7, "left.action": 7}
    for name, size in vectors_in.items():
        port = station.GetInputPort(name)
        assert port.get_data_type() == PortDataType.kVectorValued and port.size() == size
    vectors_out = {"right.state": 8, "right.joint_state": 12, "left.joint_state": 12, "right.gripper_width": 1}
    for name, size in vectors_out.items():
        port = station.GetOutputPort(name)
        assert port.get_data_type() == PortDataType.kVectorValued and port.size() == size, name
    context = station.CreateDefaultContext()
    assert isinstance(station.GetOutputPort("overhead.rgb_image").Allocate().get_value(), ImageRgba8U)
    assert isinstance(station.GetOutputPort("wrist.rgb_image").Allocate().get_value(), ImageRgba8U)
    assert isinstance(station.GetOutputPort("query_object").Eval(context), QueryObject)
    assert isinstance(station.GetOutputPort("contact_results").Eval(context), ContactResults)
    poses = station.GetOutputPort("body_poses").Eval(context)
    plant = get_plant(station)
    assert plant.get_name() == "plant" and len(poses) == plant.num_bodies()
    assert station.GetOutputPort("plant_state").size() == plant.num_multibody_states()
    state = station.GetOutputPort("right.state").Eval(context)
    # The default pose: gripper pointing down over the table, open.
    assert 0.75 < state[2] < 1.2 and np.allclose(state[3:5], 0.0, atol=0.02)
    np.testing.assert_array_equal(state[6:], [1.0, 0.0])
    assert station.GetOutputPort("right.gripper_width").Eval(context)[0] == pytest.approx(0.09, abs=1e-3)


def test_zero_action_holds_pose(station):
    s = fresh(station)
    before = s.state()
    left_before = station.GetOutputPort("left.joint_state").Eval(s.context)[:6].copy()
    s.run(ZERO, 20)  # 2 s
    after = s.state()
    assert np.linalg.norm(after[:3] - before[:3]) < 1e-3
    assert np.allclose(after[3:6], before[3:6], atol=2e-3)
    # The left arm's action port is unconnected: it holds its pose.
    left_after = station.GetOutputPort("left.joint_state").Eval(s.context)[:6]
    assert np.allclose(left_after, left_before, atol=1e-3)


def test_translation_step_moves_two_centimetres(station):
    s = fresh(station)
    s.run(ZERO, 2)
    before = s.state()
    s.run([1, 0, 0, 0, 0, 0, -1], 1)
    s.run(ZERO, 10)  # settle
    moved = s.state()[:3] - before[:3]
    assert moved[0] == pytest.approx(MAX_TRANSLATION_STEP, abs=2e-3)
    assert np.linalg.norm(moved[1:]) < 2e-3
    # Clipped: a component of 5 counts as 1. Down, in y, and two ticks.
    before = s.state()
    s.run([0, -5, 0, 0, 0, 0, -1], 2)
    s.run(ZERO, 10)
    moved = s.state()[:3] - before[:3]
    assert moved[1] == pytest.approx(-2 * MAX_TRANSLATION_STEP, abs=2e-3)


def rotation(state):
    return RotationMatrix(RollPitchYaw(state[3:6]))


@pytest.mark.parametrize("axis", [0, 2])
def test_rotation_step_rotates_as_commanded(station, axis):
    s = fresh(station)
    s.run(ZERO, 1)
    before = s.state()
    action = np.array([0, 0, 0, 0, 0, 0, -1.0])
    action[3 + axis] = 1.0
    s.run(action, 1)
    s.run(ZERO, 10)
    after = s.state()
    # World-frame rotation vector: R_after = exp(w) R_before, about the end effector's own origin.
    delta = rotation(after) @ rotation(before).inverse()
    angle_axis = delta.ToAngleAxis()
    assert angle_axis.angle() == pytest.approx(MAX_ROTATION_STEP, abs=0.01)
    expected_axis = np.eye(3)[axis]
    assert abs(np.dot(angle_axis.axis(), expected_axis)) > 0.98
    assert np.linalg.norm(after[:3] - before[:3]) < 2e-3


def test_action_takes_effect_at_its_tick(station):
    s = fresh(station)
    s.run(ZERO, 3)  # now exactly at a tick (t = 0.3)
    target = station.GetSubsystemByName("right_controller").GetSubsystemByName("ee_target")
    target_context = target.GetMyContextFromRoot(s.context)
    before = target.GetOutputPort("X_WE_desired").Eval(target_context).translation().copy()
    tcp_before = s.state()[:3]
    s.port.FixValue(s.context, np.array([1, 0, 0, 0, 0, 0, -1.0]))
    # At the tick itself the target already includes this action...
    now = target.GetOutputPort("X_WE_desired").Eval(target_context).translation()
    assert now[0] - before[0] == pytest.approx(MAX_TRANSLATION_STEP, abs=1e-9)
    # ...and the arm moves within this tick, not one tick later.
    s.simulator.AdvanceTo(s.context.get_time() + 0.099)
    assert s.state()[0] - tcp_before[0] > 0.5 * MAX_TRANSLATION_STEP


def test_gripper_command_and_state(station):
    s = fresh(station)
    s.run([0, 0, 0, 0, 0, 0, 1.0], 5)
    np.testing.assert_array_equal(s.state()[6:], [0.0, 1.0])
    assert station.GetOutputPort("right.gripper_width").Eval(s.context)[0] < 0.01
    s.run([0, 0, 0, 0, 0, 0, -0.3], 5)
    np.testing.assert_array_equal(s.state()[6:], [1.0, 0.0])
    assert station.GetOutputPort("right.gripper_width").Eval(s.context)[0] > 0.085


def test_target_driven_into_table_does_not_wind_up(station):
    s = fresh(station)
    start = s.state()
    s.run([0, 0, -1, 0, 0, 0, -1], 25)  # 50 cm down: the table stops the fingers after ~15 cm
    low = s.state()
    assert low[2] > 0.75 + 0.015  # fingertips on the table top, TCP above it
    target = station.GetSubsystemByName("right_controller").GetSubsystemByName("ee_target")
    X = target.GetOutputPort("X_WE_desired").Eval(target.GetMyContextFromRoot(s.context))
    assert np.linalg.norm(X.translation() - low[:3]) <= 0.03 + 1e-6
    # Reversing rises at once: no 35 cm of wound-up target to unwind first.
    s.run([0, 0, 1, 0, 0, 0, -1], 4)
    s.run(ZERO, 5)
    assert s.state()[2] - low[2] > 0.05
    assert s.state()[2] < start[2]


def test_set_arm_positions_reanchors(station):
    s = fresh(station)
    q = np.array(load_scenario().initial_right_q) + np.array([0.2, -0.1, 0.1, 0, 0.1, 0.3])
    set_arm_positions(station, s.context, "right", q)
    moved = s.state()
    s.run(ZERO, 10)
    assert np.linalg.norm(s.state()[:3] - moved[:3]) < 1e-3
    np.testing.assert_allclose(station.GetOutputPort("right.joint_state").Eval(s.context)[:6], q, atol=2e-3)
    with pytest.raises(ValueError, match="unknown arm"):
        set_arm_positions(station, s.context, "middle", q)
    with pytest.raises(ValueError, match="6 finite"):
        set_arm_positions(station, s.context, "right", q[:5])


def test_initial_joints_set_in_plant_context_are_picked_up(station):
    # A task may move the arm in the plant context before the episode: the controller anchors there at init.
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    plant = get_plant(station)
    right = plant.GetModelInstanceByName("right")
    q = np.array(load_scenario().initial_right_q) + np.array([-0.15, 0.1, 0, 0, -0.1, 0])
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), right, np.concatenate([q, [0.045, 0.045]]))
    simulator.Initialize()
    s = Stepper(station, simulator)
    before = s.state()
    s.run(ZERO, 10)
    assert np.linalg.norm(s.state()[:3] - before[:3]) < 1e-3


@pytest.mark.parametrize("bad, words", [
    ([np.nan, 0, 0, 0, 0, 0, 0], ["non-finite", "[0]"]),
    ([0, 0, 0, 0, np.inf, 0, 0], ["non-finite", "[4]"]),
    ([0, 0, 0, 0, 0, 0, -np.inf], ["non-finite", "[6]"]),
])
def test_non_finite_action_raises_and_never_reaches_the_plant(station, bad, words):
    s = fresh(station)
    s.run(ZERO, 1)
    plant = get_plant(station)
    q_before = plant.GetPositions(plant.GetMyContextFromRoot(s.context)).copy()
    with pytest.raises(ValueError) as info:
        s.run(bad, 1)
    for word in words:
        assert word in str(info.value)
    q_after = plant.GetPositions(plant.GetMyContextFromRoot(s.context))
    assert np.all(np.isfinite(q_after)) and np.allclose(q_after, q_before, atol=1e-6)
    with pytest.raises(ValueError, match="non-finite"):
        fix_action(station, s.context, bad)


def test_wrong_size_action_raises(station):
    context = station.CreateDefaultContext()
    with pytest.raises(ValueError, match=r"shape \(6,\).*expected \(7,\)"):
        fix_action(station, context, np.zeros(6))
    with pytest.raises(ValueError, match="shape"):
        fix_action(station, context, np.zeros((1, 7)))
    with pytest.raises(ValueError, match="unknown arm"):
        fix_action(station, context, np.zeros(7), side="center")
    # Fixed on the port directly, Drake itself refuses a wrong size.
    with pytest.raises(RuntimeError, match="size=7"):
        station.GetInputPort("right.action").FixValue(context, np.zeros(6))


def test_observations_do_not_feed_through_from_actions(station):
    # A policy closes the loop right.state -> right.action; a feedthrough would make it an algebraic loop.
    action = station.GetInputPort("right.action").get_index()
    for name in ("right.state", "right.joint_state", "right.gripper_width", "overhead.rgb_image", "wrist.rgb_image",
                 "body_poses", "plant_state"):
        assert not station.HasDirectFeedthrough(action, station.GetOutputPort(name).get_index()), name


def test_out_of_reach_target_respects_limits_and_returns_at_once(station):
    s = fresh(station)
    plant = get_plant(station)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    s.run([1, 0, 0.3, 0, 0, 0, -1], 30)  # 60 cm forward: past the arm's reach
    q = plant.GetPositions(plant.GetMyContextFromRoot(s.context))
    assert np.all(q >= lower - 1e-3) and np.all(q <= upper + 1e-3)
    far = s.state()
    assert far[0] < 0.9  # stopped at the edge of the workspace
    s.run([-1, 0, 0, 0, 0, 0, -1], 3)
    s.run(ZERO, 5)
    assert far[0] - s.state()[0] > 0.03  # no wound-up target to unwind first


def test_left_arm_follows_its_own_action(station):
    s = fresh(station)
    left_port = station.GetInputPort("left.action")
    before = station.GetOutputPort("left.joint_state").Eval(s.context)[:6].copy()
    right_before = s.state()
    left_port.FixValue(s.context, np.array([0, 1, 0, 0, 0, 0, 1.0]))
    s.run(ZERO, 3)
    after = station.GetOutputPort("left.joint_state").Eval(s.context)[:6]
    assert np.linalg.norm(after - before) > 0.02
    assert station.GetOutputPort("left.gripper_width").Eval(s.context)[0] < 0.01  # closed
    assert np.linalg.norm(s.state()[:3] - right_before[:3]) < 1e-3  # the right arm did not move
