"""run_episode: build the station for one sampled scene and step it one control tick at a time.

Each tick: read the observation (both cameras pulled once, the right arm's state, the instruction and, for
scripted experts, `privileged` object states), ask the policy (the task's scripted expert by default) for one
7-D action, feed it to `right.action`, advance the simulator by one control period, then check the task's success
and failure predicates. The episode ends on success, on failure (an object off the table is a failure, not an
exception) or at the task's time limit. Everything is deterministic: the same seed gives the same trajectory.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from pydrake.systems.analysis import Simulator

from rover_drake.station import build_station, get_plant, load_scenario, validate_action
from rover_drake.station.scenario import Scenario
from rover_drake.tasks.base import Scene, Task


@dataclass
class EpisodeResult:
    """What one episode did. `steps` holds the per-tick records when `record=True` (else it is empty)."""

    task: str
    condition: str
    seed: int
    scene: Scene
    success: bool
    failed: bool
    num_steps: int
    sim_time: float
    steps: dict[str, np.ndarray] = field(default_factory=dict)
    image_size: tuple[int, int] | None = None

    @property
    def instruction(self) -> str:
        return self.scene.instruction


def _rgb(station, context, port_name: str) -> np.ndarray:
    image = station.GetOutputPort(port_name).Eval(context)
    return np.array(image.data[:, :, :3], dtype=np.uint8)  # RGBA -> RGB, a copy the next tick cannot change


class EpisodeRunner:
    """The station of one scene, with its simulator; `observe()` and `step(action)` advance one tick at a time.

    `run_episode` is the usual entry point; use this class directly to drive the station from your own loop.
    """

    def __init__(self, task: Task, scene: Scene, scenario: Scenario | None = None, meshcat=None):
        self.task, self.scene = task, scene
        scenario = copy.deepcopy(scenario) if scenario is not None else load_scenario()
        task.add_to_scenario(scenario, scene)
        self.scenario = scenario
        self.control_period = float(scenario.control_period)
        self.station = build_station(scenario, meshcat=meshcat)
        self.plant = get_plant(self.station)
        self.simulator = Simulator(self.station)
        self.context = self.simulator.get_mutable_context()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        task.set_initial_state(self.plant, self.plant_context, scene)
        self._action_port = self.station.GetInputPort("right.action")
        self._action_port.FixValue(self.context, np.zeros(7))
        self.simulator.Initialize()
        self.cameras = [c for c in ("overhead", "wrist") if self.station.HasOutputPort(f"{c}.rgb_image")]

    @property
    def time(self) -> float:
        return float(self.context.get_time())

    def observe(self, render: bool = True, privileged: bool = True) -> dict[str, Any]:
        """The observation dict of docs/interfaces.md at the current tick (cameras rendered when `render`)."""
        obs: dict[str, Any] = {
            "state": np.asarray(self.station.GetOutputPort("right.state").Eval(self.context), dtype=np.float32),
            "instruction": self.scene.instruction,
            "time": self.time,
        }
        if render:
            for cam in self.cameras:
                obs[cam] = _rgb(self.station, self.context, f"{cam}.rgb_image")
        if privileged:
            width = float(self.station.GetOutputPort("right.gripper_width").Eval(self.context)[0])
            obs["privileged"] = {**self.task.privileged(self.plant, self.plant_context, self.scene, width),
                                 "scene": self.scene}
        return obs

    def step(self, action) -> None:
        """Apply one validated action for one control period (NaN/inf or a wrong shape raise ValueError)."""
        a = validate_action(action)
        self._action_port.FixValue(self.context, a)
        # Advance to the next tick boundary by count, not by summing floats, so ticks never drift.
        tick = int(round(self.time / self.control_period)) + 1
        self.simulator.AdvanceTo(tick * self.control_period)

    def success(self) -> bool:
        return bool(self.task.success(self.plant, self.plant_context, self.scene))

    def failed(self) -> bool:
        return bool(self.task.failed(self.plant, self.plant_context, self.scene))


def _as_policy_fn(policy, rng: np.random.Generator) -> Callable[[dict], np.ndarray] | None:
    if policy is None:
        return None
    if callable(getattr(policy, "predict_action", None)):
        if getattr(policy, "frame", "world") != "world":
            raise ValueError("run_episode drives world-frame policies; wrap a local-frame policy with "
                             "rover_drake.tts.frames.local_to_world first")

        def fn(obs):
            a = np.asarray(policy.predict_action(obs, 1, rng), dtype=np.float64)
            return a.reshape(-1, 7)[0]  # one proposal; for a chunk, its first action (re-planned every tick)

        return fn
    if callable(policy):
        return policy
    raise ValueError(f"policy must be None (the scripted expert), a callable obs -> action[7], or have "
                     f"predict_action(obs, n, rng); got {type(policy).__name__}")


def run_episode(
    task: Task | str,
    condition: str = "seen",
    seed: int = 0,
    policy=None,
    *,
    scenario: Scenario | None = None,
    render: bool = True,
    record: bool = False,
    max_steps: int | None = None,
    meshcat=None,
    progress: Callable[[int], None] | None = None,
) -> EpisodeResult:
    """Run one episode of `task` under `condition` for scene `seed`.

    `policy`: None for the task's scripted expert (which sees `obs["privileged"]`), a callable obs -> action[7],
    or a world-frame base policy with `predict_action(obs, n, rng)` (rng seeded from `seed`).
    `render=False` skips the cameras (the experts do not need them); `record=True` keeps every tick's images,
    state, action and time in `result.steps` (the episode format of rover_drake/data). `max_steps` caps the
    ticks below the task's time limit. `progress(t)` is called after every tick.
    """
    from rover_drake.tasks import get_task

    if isinstance(task, str):
        task = get_task(task)
    scene = task.sample_scene(seed, condition)
    runner = EpisodeRunner(task, scene, scenario=scenario, meshcat=meshcat)
    fn = _as_policy_fn(policy, np.random.default_rng(seed))
    limit = int(round(task.time_limit / runner.control_period))
    if max_steps is not None:
        limit = min(limit, int(max_steps))
    if record and not render:
        raise ValueError("record=True needs render=True: the episode format stores both camera images")
    rec: dict[str, list] = {k: [] for k in ("overhead", "wrist", "state", "action", "time")}
    success = failed = False
    steps = 0
    while steps < limit:
        obs = runner.observe(render=render, privileged=True)
        action = task.expert_action(scene, obs) if fn is None else fn(obs)
        action = validate_action(action)
        if record:
            for cam in ("overhead", "wrist"):
                rec[cam].append(obs[cam])
            rec["state"].append(obs["state"])
            rec["action"].append(action.astype(np.float32))
            rec["time"].append(obs["time"])
        runner.step(action)
        steps += 1
        if progress is not None:
            progress(steps)
        if runner.failed():
            failed = True
            break
        if runner.success():
            success = True
            break
    result = EpisodeResult(task.name, condition, int(seed), scene, success, failed, steps, runner.time)
    if record:
        result.steps = {
            "overhead": np.stack(rec["overhead"]), "wrist": np.stack(rec["wrist"]),
            "state": np.stack(rec["state"]).astype(np.float32), "action": np.stack(rec["action"]),
            "time": np.asarray(rec["time"], dtype=np.float64),
        }
        result.image_size = tuple(int(v) for v in result.steps["overhead"].shape[1:3])
    return result
