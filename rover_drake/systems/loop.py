"""The closed loop: station -> PolicySystem (N proposals) -> PrmSystem (per-tick cache) -> RoVerSelector -> station.

`build_loop` wires one Diagram for a task scene; `run_loop_episode` steps it tick by tick and returns a summary.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder

from rover_drake.systems.arm_observation import ArmObservation
from rover_drake.systems.policy_system import PolicySystem
from rover_drake.systems.privileged_system import PrivilegedObservation
from rover_drake.systems.prm_system import PrmSystem
from rover_drake.systems.rover_selector import RoVerSelector
from rover_drake.tts import TtsConfig

CAMERAS = ("overhead", "wrist")
TIMING_KEYS = ("render", "policy", "pre_encode", "expand", "score", "total")


@dataclass
class RoverLoop:
    """The built closed loop and handles to its parts."""

    diagram: Diagram
    station: Diagram
    plant: Any
    policy_system: PolicySystem
    selector: RoVerSelector
    prm_system: PrmSystem | None
    privileged_system: PrivilegedObservation | None
    task: Any
    scene: Any
    config: TtsConfig
    control_period: float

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
        for system in (self.policy_system, self.prm_system):
            if system is not None:
                system.set_instruction(system.GetMyMutableContextFromRoot(context), self.scene.instruction)
        self.policy_system.set_scene(self.policy_system.GetMyMutableContextFromRoot(context), self.scene)
        if self.privileged_system is not None:
            self.privileged_system.set_scene(self.privileged_system.GetMyMutableContextFromRoot(context), self.scene)
        self.policy_system.set_seed(self.policy_system.GetMyMutableContextFromRoot(context), seed)
        self.selector.set_seed(self.selector.GetMyMutableContextFromRoot(context), seed)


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
) -> RoverLoop:
    """Wires the station, PolicySystem, PrmSystem and RoVerSelector into one Diagram for `scene`.

    Args:
        task: a task name or Task (`rover_drake.tasks.get_task`).
        scene: the task's Scene (`task.sample_scene(seed, condition)`); its objects are added to the scenario.
        policy: a base policy (protocol in `rover_drake.policies`); default `ScriptedNoisyPolicy(task)`.
        prm: a PRM with pre_encode/score; required when `rover` is on.
        config: the test-time-scaling settings (default `TtsConfig()`: N=8, M=24, direction-guided).
        rover: False runs the base policy alone (N=1, M=0, no PRM in the diagram).
        scenario: the station Scenario (default: the packaged one); copied, never modified.
        meshcat: a Meshcat to visualize in.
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
        raise ValueError("build_loop: RoVer needs a prm (e.g. RoverPrm(PrmConfig.preset('small'))), "
                         "or pass rover=False for the base policy alone")

    scenario = copy.deepcopy(scenario) if scenario is not None else load_scenario()
    task.add_to_scenario(scenario, scene)
    dt = float(scenario.control_period)

    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", build_station(scenario, meshcat=meshcat))
    plant = get_plant(station)

    needs_privileged = hasattr(policy, "expert")
    pol = builder.AddNamedSystem("policy", PolicySystem(policy, num_proposals=config.num_proposals,
                                                        control_period=dt, privileged=needs_privileged))
    sel = builder.AddNamedSystem("rover_selector", RoVerSelector(
        config, control_period=dt, reselect_every_step=reselect_every_step,
        initial_gripper_closed=bool(scenario.initial_right_gripper_closed)))
    state_port = _observed_state_port(builder, station, plant, sel)
    priv = None
    if needs_privileged:
        priv = builder.AddNamedSystem("privileged", PrivilegedObservation(task, plant))
        builder.Connect(station.GetOutputPort("plant_state"), priv.GetInputPort("plant_state"))
        builder.Connect(priv.GetOutputPort("privileged"), pol.GetInputPort("privileged"))
    prm_sys = None
    if rover:
        prm_sys = builder.AddNamedSystem("prm", PrmSystem(prm, control_period=dt))
    for sink in (pol, prm_sys):
        if sink is not None:
            connect_observation(builder, station, sink, state_port)
    builder.Connect(state_port, sel.GetInputPort("state"))
    builder.Connect(pol.GetOutputPort("proposals"), sel.GetInputPort("proposals"))
    if prm_sys is not None:
        builder.Connect(prm_sys.GetOutputPort("prm"), sel.GetInputPort("prm"))
    builder.Connect(sel.GetOutputPort("action"), station.GetInputPort("right.action"))
    builder.ExportOutput(sel.GetOutputPort("diagnostics"), "diagnostics")
    builder.ExportOutput(sel.GetOutputPort("action"), "action")
    for cam in CAMERAS:
        builder.ExportOutput(station.GetOutputPort(f"{cam}.rgb_image"), f"{cam}.rgb_image")
    diagram = builder.Build()
    diagram.set_name("rover_loop")
    return RoverLoop(diagram=diagram, station=station, plant=plant, policy_system=pol, selector=sel,
                     prm_system=prm_sys, privileged_system=priv, task=task, scene=scene, config=config,
                     control_period=dt)


def connect_observation(builder: DiagramBuilder, station, sink, state_port=None) -> None:
    """Connects the station's cameras (`overhead`, `wrist`) and arm state to the same-named inputs of `sink`
    (a PolicySystem or PrmSystem); `state_port` overrides the station's `right.state`."""
    for cam in CAMERAS:
        builder.Connect(station.GetOutputPort(f"{cam}.rgb_image"), sink.GetInputPort(cam))
    builder.Connect(state_port if state_port is not None else station.GetOutputPort("right.state"),
                    sink.GetInputPort("state"))


def _observed_state_port(builder, station, plant, selector):
    """The port the policy, PRM and selector read the arm state from.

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


@dataclass
class EpisodeSummary:
    """What `run_loop_episode` reports (also as a JSON-ready dict via `as_dict`)."""

    success: bool
    failed: bool
    steps: int
    sim_s: float
    wall_s: float
    tick_ms: dict = field(default_factory=dict)  # mean per selection tick: render, policy, pre_encode, ...
    fallbacks: dict = field(default_factory=dict)
    rover: bool = True
    N: int = 1
    M: int = 0
    mode: str = "dg"

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")

    def as_dict(self) -> dict:
        return {"success": bool(self.success), "failed": bool(self.failed), "steps": int(self.steps),
                "sim_s": round(self.sim_s, 4), "wall_s": round(self.wall_s, 4),
                "real_time_factor": round(self.real_time_factor, 4),
                "tick_ms": {k: round(v, 3) for k, v in self.tick_ms.items()}, "fallbacks": dict(self.fallbacks),
                "rover": self.rover, "N": self.N, "M": self.M, "mode": self.mode if self.rover else "none"}


def run_loop_episode(
    loop: RoverLoop,
    seed: int = 0,
    max_steps: int | None = None,
    stop_on_success: bool = True,
    stop_on_failure: bool = True,
    on_tick: Callable[[int, Any, Any], None] | None = None,
    simulator: Simulator | None = None,
    realtime_rate: float = 0.0,
    progress: bool = False,
) -> EpisodeSummary:
    """Steps the loop one control tick at a time until success, failure or `max_steps` (default: the task's
    time limit), and returns the summary.

    `on_tick(k, loop, context)` is called at each tick time before the tick's action runs (the selection is
    computed there once and reused by the update; e.g. record the cameras from `loop.diagram` outputs).
    `progress` shows a tqdm bar over the ticks on stderr.
    """
    dt = loop.control_period
    if max_steps is None:
        max_steps = int(round(float(getattr(loop.task, "time_limit", 20.0)) / dt))
    if simulator is None:
        simulator = Simulator(loop.diagram)
    simulator.set_target_realtime_rate(realtime_rate)
    context = simulator.get_mutable_context()
    loop.reset(context, seed)
    simulator.Initialize()
    plant_context = loop.plant.GetMyContextFromRoot(context)
    diag_port = loop.diagram.GetOutputPort("diagnostics")
    sums = {k: 0.0 for k in TIMING_KEYS}
    n_select = 0
    success = failed = False
    steps = 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=max_steps, desc="episode", unit="tick", leave=False)
    wall0 = time.perf_counter()
    for k in range(max_steps):
        if bar is not None and k > 0:
            bar.update(1)
        simulator.AdvanceTo(k * dt)  # stops at tick k before its events: the pre-update Context
        if k > 0:
            success = bool(loop.task.success(loop.plant, plant_context, loop.scene))
            failed = bool(loop.task.failed(loop.plant, plant_context, loop.scene))
            if (success and stop_on_success) or (failed and stop_on_failure):
                break
        diag = diag_port.Eval(context)  # the tick's selection (cached; the update reuses it)
        if diag.source == "select":
            n_select += 1
            for key in TIMING_KEYS:
                sums[key] += diag.timings_ms.get(key, 0.0)
        if on_tick is not None:
            on_tick(k, loop, context)
        steps = k + 1
    else:
        simulator.AdvanceTo(max_steps * dt)
        success = bool(loop.task.success(loop.plant, plant_context, loop.scene))
        failed = bool(loop.task.failed(loop.plant, plant_context, loop.scene))
    wall = time.perf_counter() - wall0
    if bar is not None:
        bar.close()
    diag = loop.selector.last_diagnostics(loop.selector.GetMyContextFromRoot(context))
    cfg = loop.config
    return EpisodeSummary(
        success=success, failed=failed, steps=steps, sim_s=float(context.get_time()), wall_s=wall,
        tick_ms={k: v / max(n_select, 1) for k, v in sums.items()}, fallbacks=dict(diag.fallback_counts),
        rover=loop.rover, N=cfg.num_proposals, M=cfg.num_expansions, mode=cfg.mode,
    )


def find_prm_checkpoint() -> "Path | None":
    """The shipped PRM checkpoint folder under models/checkpoints/, if any.

    A checkpoint is a folder with config.json + model.safetensors whose config is a PrmConfig (it has the
    `dir_dim` and `resampler_latents` fields). Among several, names containing "prm" come first, then "small",
    then by name.
    """
    import json
    from pathlib import Path

    from rover_drake.paths import checkpoints_dir

    try:
        root = checkpoints_dir()
    except FileNotFoundError:
        return None
    if not root.is_dir():
        return None
    found = []
    for folder in sorted(p for p in root.rglob("config.json")):
        folder = folder.parent
        if not (folder / "model.safetensors").is_file():
            continue
        try:
            cfg = json.loads((folder / "config.json").read_text())
        except (OSError, ValueError):
            continue
        if isinstance(cfg, dict) and {"dir_dim", "resampler_latents"} <= set(cfg):
            found.append(Path(folder))
    found.sort(key=lambda p: ("prm" not in p.name.lower(), "small" not in p.name.lower(), p.name))
    return found[0] if found else None


def default_prm(preset: str = "small", device: str | None = None, seed: int = 0) -> tuple[Any, str]:
    """The PRM to use out of the box, and a sentence saying which one it is.

    The shipped checkpoint when there is one; otherwise a freshly initialised (untrained) `preset` PRM, whose
    scores carry no information: it exercises the loop and its timing, not RoVer's gains.
    """
    import torch

    from rover_drake.prm.configuration_prm import PrmConfig
    from rover_drake.prm.modeling_prm import RoverPrm

    folder = find_prm_checkpoint()
    if folder is not None:
        return RoverPrm.from_pretrained(folder, device=device), f"trained PRM checkpoint {folder}"
    torch.manual_seed(seed)
    prm = RoverPrm(PrmConfig.preset(preset), device=device)
    return prm, (f"an UNTRAINED '{preset}' PRM (no PRM checkpoint under models/checkpoints/): its scores are "
                 "random, so RoVer's choices here are uninformed")
