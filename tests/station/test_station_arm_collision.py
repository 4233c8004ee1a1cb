"""The arm links collide: a forearm swept through a post knocks it over; nothing touches at the default pose."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from rover_drake.station import build_station, get_plant, load_scenario, set_arm_positions
from rover_drake.station.arm_controller import ARM_JOINTS, FINGER_JOINTS
from rover_drake.station.scenario import DEFAULT_SCENARIO_FILE

POST_SDF = Path(__file__).with_name("post.sdf").resolve()
# The right arm's base stands at world (0, -0.25); the post stands 0.42 m in front of it, on the table.
POST_XY = (0.42, -0.25)
ARM_LINKS = ("base", "shoulder", "upper_arm", "forearm", "wrist1", "wrist2", "wrist3")
HAND = {"gripper", "left_finger", "right_finger"}


def sweep_pose(yaw: float) -> np.ndarray:
    # The upper arm leans forward and down (elbow at z 0.85), the forearm is level, pointing away from the base,
    # its underside at 0.81 (the post's top is at 0.85, the table at 0.75), and the wrist turns the gripper up.
    return np.array([yaw, 2.246, -0.675, 0.0, -np.pi / 2, 0.0])


def scenario_with_post():
    post = f"""- add_model:
    name: post
    file: file://{POST_SDF}
    default_free_body_pose:
      post:
        translation: [{POST_XY[0]}, {POST_XY[1]}, 0.80]
cameras:"""
    text = DEFAULT_SCENARIO_FILE.read_text().replace("directives: []\ncameras:", "directives:\n" + post, 1)
    return load_scenario(data=text)


def body_pairs_in_contact(station, context):
    plant = get_plant(station)
    results = station.GetOutputPort("contact_results").Eval(context)
    pairs = []
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        pairs.append(tuple(plant.get_body(b) for b in (info.bodyA_index(), info.bodyB_index())))
    assert results.num_hydroelastic_contacts() == 0  # the station's geometry is all point contact
    return pairs


def test_every_arm_link_has_collision_geometry():
    station = build_station(load_scenario())
    plant = get_plant(station)
    for side in ("left", "right"):
        instance = plant.GetModelInstanceByName(side)
        for link in ARM_LINKS + tuple(sorted(HAND)):
            body = plant.GetBodyByName(link, instance)
            assert plant.GetCollisionGeometriesForBody(body), f"{side}::{link} has no collision geometry"


def test_nothing_touches_at_the_default_pose():
    station = build_station(load_scenario())
    context = station.CreateDefaultContext()
    query = station.GetOutputPort("query_object").Eval(context)
    assert query.ComputePointPairPenetration() == []
    simulator = Simulator(station)
    simulator.Initialize()
    simulator.AdvanceTo(0.5)
    assert body_pairs_in_contact(station, simulator.get_context()) == []


def test_forearm_sweeps_a_post_over():
    """Joint targets yaw the right arm (j1) so that its level forearm passes through where the post stands.

    Without collision geometry on the arm links (before this test was written) the post stayed put (0.3 mm of
    settling); with it the forearm, and not the hand, pushes the post several centimetres.
    """
    station = build_station(scenario_with_post())
    plant = get_plant(station)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    yaws = np.linspace(-0.45, 0.45, 46)  # 0.02 rad per 0.1 s tick; the post sits at yaw 0
    set_arm_positions(station, context, "right", sweep_pose(yaws[0]))
    station.GetInputPort("right.action").FixValue(context, np.array([0, 0, 0, 0, 0, 0, -1.0]))
    simulator.Initialize()

    right = plant.GetModelInstanceByName("right")
    controller = station.GetSubsystemByName("right_controller")
    diff_ik, target = controller.GetSubsystemByName("diff_ik"), controller.GetSubsystemByName("ee_target")
    tcp = plant.GetFrameByName("tcp", right)
    scratch = plant.CreateDefaultContext()
    post = plant.GetBodyByName("post")
    plant_context = plant.GetMyContextFromRoot(context)
    start = post.EvalPoseInWorld(plant_context).translation().copy()

    pushers = set()
    for yaw in yaws:
        # Drive the joint targets: the integrator's positions and an end-effector target on them, so that the
        # differential IK holds q (the PD then pulls the arm there).
        q = sweep_pose(yaw)
        plant.SetPositions(scratch, right, np.r_[q, [0.045] * len(FINGER_JOINTS)])
        diff_ik.SetPositions(diff_ik.GetMyMutableContextFromRoot(context), q)
        target.set_target(target.GetMyMutableContextFromRoot(context),
                          plant.CalcRelativeTransform(scratch, plant.world_frame(), tcp))
        simulator.AdvanceTo(round(context.get_time() / 0.1 + 1) * 0.1)
        for a, b in body_pairs_in_contact(station, context):
            if post in (a, b):
                other = b if a is post else a
                pushers.add((plant.GetModelInstanceName(other.model_instance()), other.name()))
            else:
                # The arm itself touches nothing else (not the table, not itself) on the way.
                assert right not in (a.model_instance(), b.model_instance()), (a.name(), b.name())

    measured = plant.GetPositions(plant_context, right)[:len(ARM_JOINTS)]
    assert measured[0] == pytest.approx(yaws[-1], abs=0.02)  # the sweep went through
    moved = np.linalg.norm(post.EvalPoseInWorld(plant_context).translation()[:2] - start[:2])
    assert moved > 0.03, f"the post moved only {moved * 1000:.1f} mm"
    arm_pushers = {name for model, name in pushers if model == "right"}
    assert "forearm" in arm_pushers and not arm_pushers & HAND, pushers
