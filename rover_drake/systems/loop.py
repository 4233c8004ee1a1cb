"""The closed loop, wiring only: station -> ObservationSystem -> PolicySystem (N proposals) and PrmSystem
(per-tick cache) -> RoVerSelector -> station.

`build_loop` wires one Diagram for a task scene; `rover_drake.rollout.run_episode` steps it.
"""

from __future__ import annotations

import copy
import gc
import weakref
from dataclasses import dataclass
from typing import Any

from pydrake.systems.framework import Diagram, DiagramBuilder

from rover_drake.interfaces import CAMERAS
from rover_drake.systems.arm_observation import ArmObservation
from rover_drake.systems.observation_system import ObservationSystem
from rover_drake.systems.policy_system import PolicySystem
from rover_drake.systems.privileged_system import PrivilegedObservation
from rover_drake.systems.prm_system import PrmSystem
from rover_drake.systems.rover_selector import RoVerSelector
from rover_drake.tts import TtsConfig


@dataclass
class RoVerLoop:
    """The built closed loop and handles to its parts."""

    diagram: Diagram
    station: Diagram
    plant: Any
    observation_system: ObservationSystem
    policy_system: PolicySystem
    selector: RoVerSelector
    prm_system: PrmSystem | None
    privileged_system: PrivilegedObservation | None
    task: Any
    scene: Any
    config: TtsConfig
    control_period: float

    def __post_init__(self) -> None:
        weakref.finalize(self, _note_dropped)

    @property
    def rover(self) -> bool:
        """True when test-time scaling is on (anything beyond the base policy's single proposal)."""
        return self.prm_system is not None

    def create_context(self, seed: int = 0):
        """A fresh root Context with the scene's initial state, instruction and seeds set."""
        context = self.diagram.CreateDefaultContext()
        self.reset(context, seed)
        return context

    def reset(self, context, seed: int = 0) -> None:
        """Puts `context` at the episode start: time 0, default state, the scene's poses, instruction and seeds."""
        context.SetTime(0.0)
        context.SetTimeStateAndParametersFrom(self.diagram.CreateDefaultContext())
        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        self.task.set_initial_state(self.plant, plant_context, self.scene)
        self.observation_system.set_instruction(self.observation_system.GetMyMutableContextFromRoot(context),
                                                self.scene.instruction)
        if self.privileged_system is not None:
            self.privileged_system.set_scene(self.privileged_system.GetMyMutableContextFromRoot(context), self.scene)
        self.policy_system.set_seed(self.policy_system.GetMyMutableContextFromRoot(context), seed)
        self.selector.set_seed(self.selector.GetMyMutableContextFromRoot(context), seed)


# A dropped loop's Diagram is not freed by reference counting: pydrake ties every system to its builder, its
# ports and its parent Diagram with reference cycles (visible to the collector, see station/lifetime.py), and a
# long-lived process (an evaluation worker) reaches a full collection only rarely, so dropped loops pile up (about
# 5 MB each). The RoVerLoop itself is in no cycle: its finalizer counts the drops, and the episode runner collects
# when there are some (`collect_dropped_loops`).
_dropped = 0


def _note_dropped() -> None:
    global _dropped
    _dropped += 1


def collect_dropped_loops() -> int:
    """Runs a full garbage collection if a RoVerLoop was dropped since the last one (it frees their Diagrams);
    returns how many had been dropped (0: nothing to do, no collection ran)."""
    global _dropped
    dropped, _dropped = _dropped, 0
    if dropped:
        gc.collect()
    return dropped


def build_loop(
    task: Any,
    scene: Any,
    policy: Any = None,
    prm: Any = None,
    config: TtsConfig | None = None,
    *,
    rover: bool = True,
    scenario: Any = None,
    meshcat: Any = None,
    reselect_every_step: bool = False,
    cameras: bool = True,
    privileged: bool = False,
) -> RoVerLoop:
    """Wires the station, ObservationSystem, PolicySystem, PrmSystem and RoVerSelector into one Diagram.

    Args:
        task: a task name or Task (`rover_drake.tasks.get_task`).
        scene: the task's Scene (`task.sample_scene(seed, condition)`); its objects are added to the scenario.
        policy: a base policy (protocol in `rover_drake.policies`); default `ScriptedNoisyPolicy(task)`.
        prm: a PRM with pre_encode/score; required when `rover` is on.
        config: the test-time-scaling settings (default `TtsConfig()`: N=8, M=24, direction-guided); the
            PolicySystem draws `config.num_proposals`, the one source of N.
        rover: False runs the base policy alone (N=1, M=0, no PRM in the diagram).
        scenario: the station Scenario (default: the packaged one); copied, never modified.
        meshcat: a Meshcat to visualize in.
        cameras: False leaves the images out of the observation (scripted policies only; much faster).
        privileged: True adds the PrivilegedObservation (`obs["privileged"]`: the scene and the task's privileged
            state) to the observation even for a learned policy, so that an evaluation can compute the scripted
            expert's action at every tick (the oracle selector, the PRM ranking statistics). Learned policies and
            the PRM ignore that entry. Scripted experts (policies with `expert`) always get it.
    """
    from rover_drake.station import build_station, get_plant, load_scenario

    if isinstance(task, str):
        from rover_drake.tasks import get_task

        task = get_task(task)
    if policy is None:
        from rover_drake.policies import ScriptedNoisyPolicy

        policy = ScriptedNoisyPolicy(task)
    if not rover:
        config = TtsConfig(num_proposals=1, num_expansions=0)
    elif config is None:
        config = TtsConfig()
    if rover and prm is None and (config.num_proposals > 1 or config.num_expansions > 0):
        raise ValueError("build_loop: RoVer needs a prm (e.g. RoVerPrm(PrmConfig.preset('small'))), "
                         "or pass rover=False for the base policy alone")
    if rover and not cameras:
        raise ValueError("build_loop: the PRM needs the cameras; cameras=False goes with rover=False")

    scenario = copy.deepcopy(scenario) if scenario is not None else load_scenario()
    task.add_to_scenario(scenario, scene)
    dt = float(scenario.control_period)

    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", build_station(scenario, meshcat=meshcat))
    plant = get_plant(station)

    needs_privileged = hasattr(policy, "expert") or bool(privileged)
    obs = builder.AddNamedSystem("observation", ObservationSystem(cameras=cameras, privileged=needs_privileged))
    pol = builder.AddNamedSystem("policy", PolicySystem(policy, num_proposals=config.num_proposals,
                                                        control_period=dt))
    sel = builder.AddNamedSystem("rover_selector", RoVerSelector(
        config, control_period=dt, reselect_every_step=reselect_every_step,
        initial_gripper_closed=bool(scenario.initial_right_gripper_closed)))
    state_port = _observed_state_port(builder, station, plant, sel)
    connect_observation(builder, station, obs, state_port)
    priv = None
    if needs_privileged:
        priv = builder.AddNamedSystem("privileged", PrivilegedObservation(task, plant))
        builder.Connect(station.GetOutputPort("plant_state"), priv.GetInputPort("plant_state"))
        builder.Connect(priv.GetOutputPort("privileged"), obs.GetInputPort("privileged"))
    builder.Connect(obs.GetOutputPort("observation"), pol.GetInputPort("observation"))
    prm_sys = None
    if rover:
        prm_sys = builder.AddNamedSystem("prm", PrmSystem(prm, control_period=dt))
        builder.Connect(obs.GetOutputPort("observation"), prm_sys.GetInputPort("observation"))
        builder.Connect(prm_sys.GetOutputPort("prm"), sel.GetInputPort("prm"))
    builder.Connect(state_port, sel.GetInputPort("state"))
    builder.Connect(pol.GetOutputPort("proposals"), sel.GetInputPort("proposals"))
    if pol.HasInputPort("selects_in"):  # a policy with history stores only the frames a selection reads
        builder.Connect(sel.GetOutputPort("selects_in"), pol.GetInputPort("selects_in"))
    builder.Connect(sel.GetOutputPort("action"), station.GetInputPort("right.action"))
    builder.ExportOutput(sel.GetOutputPort("diagnostics"), "diagnostics")
    builder.ExportOutput(sel.GetOutputPort("action"), "action")
    builder.ExportOutput(obs.GetOutputPort("observation"), "observation")
    for cam in CAMERAS:
        builder.ExportOutput(station.GetOutputPort(f"{cam}.rgb_image"), f"{cam}.rgb_image")
    diagram = builder.Build()
    diagram.set_name("rover_loop")
    return RoVerLoop(diagram=diagram, station=station, plant=plant, observation_system=obs, policy_system=pol,
                     selector=sel, prm_system=prm_sys, privileged_system=priv, task=task, scene=scene,
                     config=config, control_period=dt)


def connect_observation(builder: DiagramBuilder, station, observation: ObservationSystem, state_port=None) -> None:
    """Connects the station's cameras (unless the ObservationSystem has none) and arm state to an
    ObservationSystem; `state_port` overrides the station's `right.state`."""
    if observation.has_cameras:
        for cam in CAMERAS:
            builder.Connect(station.GetOutputPort(f"{cam}.rgb_image"), observation.GetInputPort(cam))
    builder.Connect(state_port if state_port is not None else station.GetOutputPort("right.state"),
                    observation.GetInputPort("state"))


def _observed_state_port(builder, station, plant, selector):
    """The port the observation and the selector read the arm state from.

    The station's `right.state` when it does not depend on this tick's `right.action`; otherwise an ArmObservation
    (pose from the body poses, gripper from the selector's last executed command), which keeps the loop free of an
    algebraic loop and means the same thing.
    """
    action = station.GetInputPort("right.action").get_index()
    state = station.GetOutputPort("right.state").get_index()
    if not station.HasDirectFeedthrough(action, state):
        return station.GetOutputPort("right.state")
    from rover_drake.station.arm_controller import TCP_FRAME

    tcp = plant.GetFrameByName(TCP_FRAME, plant.GetModelInstanceByName("right"))
    obs = builder.AddNamedSystem("right_observation", ArmObservation(tcp.body().index(), tcp.GetFixedPoseInBodyFrame()))
    builder.Connect(station.GetOutputPort("body_poses"), obs.GetInputPort("body_poses"))
    builder.Connect(selector.GetOutputPort("gripper_onehot"), obs.GetInputPort("gripper_onehot"))
    return obs.GetOutputPort("state")
