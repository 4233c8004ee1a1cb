"""build_station: the dual-arm Drake station of docs/interfaces.md.

In the order of Drake's hardware_sim and manipulation's station: the plant config, then the plant and scene (the
robot plus the scenario's directives), then the per-arm drivers (differential IK onto PD actuators), then the
cameras, then the exported ports, named `{instance}.{signal}`.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import (
    CollisionFilterDeclaration,
    LightParameter,
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatVisualizer,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import AddWeld, AddModel, ModelDirective, ModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import ScopedName
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.sensors import CameraConfig, RgbdSensor

from rover_drake.station.action import validate_action
from rover_drake.station.arm_controller import ARM_JOINTS, FINGER_JOINTS, TCP_FRAME, build_arm_controller
from rover_drake.station.arm_state import ArmStateReporter
from rover_drake.station.parsing import make_parser, model_url
from rover_drake.station.scenario import ARMS, Scenario, load_scenario

ARM_URL = model_url("robot/arm.sdf")
TORSO_URL = model_url("robot/torso.sdf")
# The scene's geometry that tasks build on (the default scenario's table).
TABLE_TOP_Z = 0.75  # world height of the table's top surface, m
TABLE_CENTER_XY = (0.6, 0.0)
TABLE_SIZE_XY = (0.70, 1.20)
# Where the right arm reaches comfortably with the gripper pointing down (world x, y ranges in m).
RIGHT_WORKSPACE_X = (0.35, 0.70)
RIGHT_WORKSPACE_Y = (-0.45, 0.05)


def robot_directives() -> list[ModelDirective]:
    """The robot: the torso welded to the world, the `left` and `right` arms welded on its mounts."""
    directives = [
        ModelDirective(add_model=AddModel(name="torso", file=TORSO_URL)),
        ModelDirective(add_weld=AddWeld(parent="world", child="torso::torso")),
    ]
    for side in ARMS:
        directives.append(ModelDirective(add_model=AddModel(name=side, file=ARM_URL)))
        directives.append(ModelDirective(add_weld=AddWeld(parent=f"torso::{side}_mount", child=f"{side}::base")))
    return directives


def resolve_frame(plant: MultibodyPlant, name: str):
    """A plant frame from "world" or a scoped name such as "right::gripper"; ValueError naming it otherwise."""
    if name in ("", "world"):
        return plant.world_frame()
    scoped = ScopedName.Parse(name)
    instance_name, frame_name = scoped.get_namespace(), scoped.get_element()
    if not instance_name or not plant.HasModelInstanceNamed(instance_name):
        raise ValueError(f"unknown frame {name!r}: expected 'world' or '<model instance>::<frame>'")
    instance = plant.GetModelInstanceByName(instance_name)
    if not plant.HasFrameNamed(frame_name, instance):
        raise ValueError(f"unknown frame {name!r}: model instance {instance_name!r} has no frame {frame_name!r}")
    return plant.GetFrameByName(frame_name, instance)


def _instance_indices(plant: MultibodyPlant, instance, joint_names):
    """Indices of the named joints' q and v within the instance's state vector [q, v]."""
    q_starts = sorted(plant.get_joint(j).position_start() for j in plant.GetJointIndices(instance)
                      if plant.get_joint(j).num_positions() > 0)
    v_starts = sorted(plant.get_joint(j).velocity_start() for j in plant.GetJointIndices(instance)
                      if plant.get_joint(j).num_velocities() > 0)
    nq = plant.num_positions(instance)
    q_idx = [q_starts.index(plant.GetJointByName(n, instance).position_start()) for n in joint_names]
    v_idx = [nq + v_starts.index(plant.GetJointByName(n, instance).velocity_start()) for n in joint_names]
    return q_idx, v_idx


def _filter_torso_shoulders(plant: MultibodyPlant, scene_graph: SceneGraph, arms: dict) -> None:
    """No contact between the torso and each arm's base and shoulder (they meet at the mount).

    The arm's own near neighbours are filtered in arm.sdf's collision filter groups; the torso is another model
    instance, so its pairs are declared here. The upper arm and everything beyond it still collide with the torso.
    """
    torso = plant.GetBodyByName("torso", plant.GetModelInstanceByName("torso"))
    torso_geometries = plant.CollectRegisteredGeometries([torso])
    for instance in arms.values():
        mount = plant.CollectRegisteredGeometries([plant.GetBodyByName(n, instance) for n in ("base", "shoulder")])
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeBetween(torso_geometries, mount))


def render_engine_params() -> RenderEngineVtkParams:
    """VTK with a soft camera headlight plus a key light from above the table, so shapes read in 3-D."""
    return RenderEngineVtkParams(lights=[
        LightParameter(type="directional", frame="camera", intensity=0.55, direction=[0.0, 0.0, 1.0]),
        LightParameter(type="directional", frame="world", intensity=0.7, direction=[-0.3, 0.35, -1.0]),
    ])


def _add_camera(builder: DiagramBuilder, plant: MultibodyPlant, scene_graph: SceneGraph, config: CameraConfig):
    renderer = config.renderer_name or "vtk"
    if not scene_graph.HasRenderer(renderer):
        scene_graph.AddRenderer(renderer, MakeRenderEngineVtk(render_engine_params()))
    config.renderer_name = renderer
    frame = resolve_frame(plant, config.X_PB.base_frame or "world")
    X_PB = frame.GetFixedPoseInBodyFrame() @ config.X_PB.GetDeterministicValue()
    color, depth = config.MakeCameras()
    sensor = RgbdSensor(plant.GetBodyFrameIdOrThrow(frame.body().index()), X_PB, color, depth)
    sensor.set_name(f"camera_{config.name}")
    builder.AddSystem(sensor)
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return sensor


def build_station(scenario: Scenario | None = None, meshcat: Meshcat | None = None) -> Diagram:
    """Builds the station Diagram (see docs/interfaces.md for its ports). `scenario` defaults to the packaged one."""
    if scenario is None:
        scenario = load_scenario()
    if not isinstance(scenario, Scenario):
        raise ValueError(f"build_station expects a Scenario (see load_scenario); got {type(scenario).__name__}")
    builder = DiagramBuilder()

    # The plant and the scene.
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    parser = make_parser(plant)
    ProcessModelDirectives(ModelDirectives(
        directives=robot_directives() + list(scenario.scene_directives) + list(scenario.directives)), plant, parser)
    arms = {side: plant.GetModelInstanceByName(side) for side in ARMS}
    _filter_torso_shoulders(plant, scene_graph, arms)
    if scenario.arm_gravity_compensation:
        for instance in arms.values():
            plant.set_gravity_enabled(instance, False)
    plant.Finalize()

    context = plant.CreateDefaultContext()
    for side, instance in arms.items():
        q0 = getattr(scenario, f"initial_{side}_q")
        for name, q in zip(ARM_JOINTS, q0):
            plant.GetJointByName(name, instance).set_default_angle(float(q))
        closed = getattr(scenario, f"initial_{side}_gripper_closed")
        gap = scenario.finger_open if not closed else max(scenario.finger_closed, 0.001)
        for name in FINGER_JOINTS:
            plant.GetJointByName(name, instance).set_default_translation(gap)
        # The PD targets are fed in actuator order; the multiplexer assumes j1..j6 then the fingers.
        order = [plant.get_joint_actuator(a).name() for a in plant.GetJointActuatorIndices(instance)]
        if order != list(ARM_JOINTS + FINGER_JOINTS):
            raise RuntimeError(f"unexpected actuator order in {side}: {order}")

    # The drivers: one differential-IK controller per arm.
    for side, instance in arms.items():
        tcp = plant.GetFrameByName(TCP_FRAME, instance)
        gripper_body = tcp.body()
        X_W_base = plant.CalcRelativeTransform(context, plant.world_frame(), plant.GetFrameByName("base", instance))
        controller = builder.AddSystem(build_arm_controller(
            f"{side}_controller", ARM_URL, X_W_base, getattr(scenario, f"initial_{side}_q"), gripper_body.index(),
            tcp.GetFixedPoseInBodyFrame(), scenario.control_period, scenario.ik_time_step,
            scenario.max_lead_distance, scenario.max_lead_angle, scenario.finger_open, scenario.finger_closed,
            getattr(scenario, f"initial_{side}_gripper_closed")))
        builder.Connect(plant.get_body_poses_output_port(), controller.GetInputPort("body_poses"))
        builder.Connect(controller.GetOutputPort("desired_state"), plant.get_desired_state_input_port(instance))

        q_idx, v_idx = _instance_indices(plant, instance, ARM_JOINTS)
        f_idx, _ = _instance_indices(plant, instance, FINGER_JOINTS)
        reporter = builder.AddNamedSystem(f"{side}_state", ArmStateReporter(
            gripper_body.index(), tcp.GetFixedPoseInBodyFrame(), q_idx, v_idx, f_idx,
            plant.num_multibody_states(instance)))
        builder.Connect(plant.get_body_poses_output_port(), reporter.GetInputPort("body_poses"))
        builder.Connect(plant.get_state_output_port(instance), reporter.GetInputPort("instance_state"))
        builder.Connect(controller.GetOutputPort("gripper_onehot"), reporter.GetInputPort("gripper_onehot"))
        builder.Connect(reporter.GetOutputPort("joint_state"), controller.GetInputPort("robot_state"))

        builder.ExportInput(controller.GetInputPort("action"), f"{side}.action")
        builder.ExportOutput(reporter.GetOutputPort("state"), f"{side}.state")
        builder.ExportOutput(reporter.GetOutputPort("joint_state"), f"{side}.joint_state")
        builder.ExportOutput(reporter.GetOutputPort("gripper_width"), f"{side}.gripper_width")

    # The cameras: rendered only when their output port is pulled.
    for name, config in scenario.cameras.items():
        sensor = _add_camera(builder, plant, scene_graph, config)
        builder.ExportOutput(sensor.color_image_output_port(), f"{name}.rgb_image")

    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)

    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    diagram = builder.Build()
    diagram.set_name("station")
    return diagram


def get_plant(station: Diagram) -> MultibodyPlant:
    """The station's MultibodyPlant (named "plant")."""
    return station.GetSubsystemByName("plant")


def fix_action(station: Diagram, station_context: Context, action, side: str = "right") -> np.ndarray:
    """Validates `action` (ValueError on NaN/inf or a shape other than (7,)) and fixes it on `{side}.action`."""
    if side not in ARMS:
        raise ValueError(f"unknown arm {side!r}; expected one of {ARMS}")
    value = validate_action(action, name=f"{side} arm action")
    station.GetInputPort(f"{side}.action").FixValue(station_context, value)
    return value


def set_arm_positions(station: Diagram, station_context: Context, side: str, q, gripper_closed: bool | None = None):
    """Moves an arm to joint positions q (6) in `station_context` and re-anchors its controller there.

    Sets the plant's joints (velocities zero), the differential-IK integrator's positions and the end-effector
    target, so that a zero action then holds the new pose.
    """
    if side not in ARMS:
        raise ValueError(f"unknown arm {side!r}; expected one of {ARMS}")
    q = np.asarray(q, dtype=float)
    if q.shape != (len(ARM_JOINTS),) or not np.all(np.isfinite(q)):
        raise ValueError(f"q must be {len(ARM_JOINTS)} finite joint angles (rad); got {q.tolist()}")
    plant = get_plant(station)
    plant_context = plant.GetMyMutableContextFromRoot(station_context)
    instance = plant.GetModelInstanceByName(side)
    for name, value in zip(ARM_JOINTS, q):
        joint = plant.GetJointByName(name, instance)
        joint.set_angle(plant_context, float(value))
        joint.set_angular_rate(plant_context, 0.0)
    controller = station.GetSubsystemByName(f"{side}_controller")
    diff_ik = controller.GetSubsystemByName("diff_ik")
    diff_ik.SetPositions(diff_ik.GetMyMutableContextFromRoot(station_context), q)
    X_WT = plant.CalcRelativeTransform(plant_context, plant.world_frame(), plant.GetFrameByName(TCP_FRAME, instance))
    target = controller.GetSubsystemByName("ee_target")
    target.set_target(target.GetMyMutableContextFromRoot(station_context), X_WT, gripper_closed)
