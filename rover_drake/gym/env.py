"""A gymnasium environment over the station: `make_env(task, condition)` builds a `pydrake.gym.DrakeGymEnv`.

The diagram is the station plus the project's ObservationSystem (and, with `privileged=True`, the
PrivilegedObservation that scripted policies read), with the station's `right.action` exported as the env's action
port. One `step` is one control tick (the scenario's `control_period`, 10 Hz).

Scenes and diagrams: a task's objects are model directives of the scenario (their colour and shape pick the model
file; targets and button panels are welded at their sampled pose), so two seeds generally need two different
diagrams. `reset(seed=s)` therefore builds the diagram of `task.sample_scene(s, condition)` through DrakeGymEnv's
simulator-factory form. Built diagrams are kept in a small LRU keyed by everything that decides the diagram (each
object's name, model file, body, and pose when welded): a repeated seed, or another seed with the same
structure, reuses one together with its Simulator and Context, which are put back to the defaults and then to
the scene's initial state (a fresh Context of the same diagram would render a few pixels differently in VTK).

Upstream quirks handled here (drake 1.51): DrakeGymEnv ignores its `info_handler` argument (it is set after
construction); its `reset` calls `SetRandomContext` after the factory unless `hardware=True` (which would overwrite
the scene's state and the instruction parameter; the factory sets the whole initial state before `Initialize`, as
`rollout.run_episode` does); its `metadata["render_modes"]` is written into the shared class dict (this env keeps
its own).
"""

from __future__ import annotations

import copy
from collections import OrderedDict
from typing import Any

import gymnasium as gym
import numpy as np
from pydrake.gym import DrakeGymEnv
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from rover_drake.interfaces import (
    ACTION_DIM,
    CAMERAS,
    OBS_INSTRUCTION,
    OBS_PRIVILEGED,
    OBS_STATE,
    OBS_TIME,
    make_observation,
)

ACTION_PORT = "action"
OBSERVATION_PORT = "observation"
RENDER_PORT = "overhead.rgb_image"
RENDER_MODES = ("rgb_array",)
GYM_OBS_KEYS = (*CAMERAS, OBS_STATE)  # what the gym observation holds; the rest of the dict is in `info`
# Bounds of the state [x, y, z, roll, pitch, yaw, open, closed]: world positions within 5 m of the origin (the
# robot reaches about 1 m), RollPitchYaw's ranges, the one-hot gripper.
STATE_LOW = np.array([-5.0, -5.0, -5.0, -np.pi, -np.pi / 2, -np.pi, 0.0, 0.0], dtype=np.float32)
STATE_HIGH = np.array([5.0, 5.0, 5.0, np.pi, np.pi / 2, np.pi, 1.0, 1.0], dtype=np.float32)


def _structure_key(scene) -> tuple:
    """Everything in a scene that decides the diagram: free objects differ only in their initial pose, which is
    state; welded ones differ in their weld pose, which is part of the plant."""
    return tuple((o.name, o.url, o.body, bool(o.fixed),
                  (tuple(float(v) for v in o.position), float(o.yaw)) if o.fixed else None)
                 for o in scene.objects)


class _BuiltScene:
    """One built diagram and handles to its parts (held by the env's LRU, not by any Drake system)."""

    __slots__ = ("diagram", "plant", "observation", "privileged", "simulator")

    def __init__(self, diagram, plant, observation, privileged) -> None:
        self.diagram, self.plant, self.observation, self.privileged = diagram, plant, observation, privileged
        self.simulator = None  # the env's one Simulator (and Context) for this diagram


def build_env_diagram(task, scene, *, scenario=None, privileged: bool = False) -> _BuiltScene:
    """The env's diagram for `scene`: station + ObservationSystem (+ PrivilegedObservation), exporting the
    station's `right.action` as `action`, the observation dict as `observation` and the overhead camera."""
    from rover_drake.station import build_station, get_plant, load_scenario
    from rover_drake.systems.loop import connect_observation
    from rover_drake.systems.observation_system import ObservationSystem
    from rover_drake.systems.privileged_system import PrivilegedObservation

    scenario = copy.deepcopy(scenario) if scenario is not None else load_scenario()
    task.add_to_scenario(scenario, scene)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", build_station(scenario))
    plant = get_plant(station)
    obs = builder.AddNamedSystem("observation", ObservationSystem(cameras=True, privileged=privileged))
    connect_observation(builder, station, obs)
    priv = None
    if privileged:
        priv = builder.AddNamedSystem("privileged", PrivilegedObservation(task, plant))
        builder.Connect(station.GetOutputPort("plant_state"), priv.GetInputPort("plant_state"))
        builder.Connect(priv.GetOutputPort("privileged"), obs.GetInputPort("privileged"))
    builder.ExportInput(station.GetInputPort("right.action"), ACTION_PORT)
    builder.ExportOutput(obs.GetOutputPort("observation"), OBSERVATION_PORT)
    builder.ExportOutput(station.GetOutputPort(f"{CAMERAS[0]}.rgb_image"), RENDER_PORT)
    diagram = builder.Build()
    diagram.set_name("rover_gym")
    return _BuiltScene(diagram, plant, obs, priv)


def policy_observation(obs: dict, info: dict) -> dict:
    """The observation dict of docs/interfaces.md from a gym observation and its `info`: the images and state
    plus the instruction and time (and `privileged` when the env was made with `privileged=True`), the form that
    the project's policies, experts and the PRM read."""
    missing = [k for k in (OBS_INSTRUCTION, OBS_TIME) if k not in info]
    if missing:
        raise ValueError(f"info lacks {missing}: pass the info dict that reset()/step() returned with this obs")
    return make_observation({c: obs[c] for c in CAMERAS}, obs[OBS_STATE], info[OBS_INSTRUCTION], info[OBS_TIME],
                            info.get(OBS_PRIVILEGED))


class RoverGymEnv(DrakeGymEnv):
    """The station as a gymnasium env (see the module docstring and `make_env`)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(self, task: Any, condition: str = "seen", *, render_mode: str | None = None,
                 time_limit: float | None = None, privileged: bool = False, scenario: Any = None,
                 seed_range: str = "train", diagram_cache: int = 2) -> None:
        from rover_drake.station import load_scenario
        from rover_drake.tasks import get_task
        from rover_drake.tasks.seeds import seed_range as _seed_range

        self.task = get_task(task) if isinstance(task, str) else task
        if not callable(getattr(self.task, "sample_scene", None)):
            raise ValueError(f"task must be a task name or a Task, got {task!r}")
        self.condition = self.task.check_condition(condition)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {render_mode!r}; expected None or one of {RENDER_MODES}")
        self._scenario = copy.deepcopy(scenario) if scenario is not None else load_scenario()
        self.control_period = float(self._scenario.control_period)
        if time_limit is None:
            time_limit = float(self.task.time_limit)
        if not (np.isfinite(time_limit) and time_limit > 0):
            raise ValueError(f"time_limit must be a positive number of seconds, got {time_limit!r}")
        self.time_limit = float(time_limit)
        self.max_steps = max(1, int(round(self.time_limit / self.control_period)))  # truncation, in control ticks
        self.privileged = bool(privileged)
        self._seed_range = _seed_range(seed_range)
        if int(diagram_cache) != diagram_cache or diagram_cache < 1:
            raise ValueError(f"diagram_cache must be an integer >= 1, got {diagram_cache!r}")
        self._cache_size = int(diagram_cache)
        self._cache: OrderedDict[tuple, _BuiltScene] = OrderedDict()
        self.stats = {"builds": 0, "reuses": 0}
        self.scene = None
        self.scene_seed = None
        self._built: _BuiltScene | None = None
        self._next_scene = None
        self._steps = 0
        self._success = False

        spaces = {}
        for cam in CAMERAS:
            cfg = self._scenario.cameras[cam]
            spaces[cam] = gym.spaces.Box(0, 255, shape=(int(cfg.height), int(cfg.width), 3), dtype=np.uint8)
        spaces[OBS_STATE] = gym.spaces.Box(STATE_LOW, STATE_HIGH, dtype=np.float32)
        # DrakeGymEnv writes its render modes into `self.metadata`: give it this instance's dict, not the class's.
        self.metadata = {"render_modes": list(RENDER_MODES), "render_fps": round(1.0 / self.control_period)}
        super().__init__(
            simulator=self._make_simulator,
            time_step=self.control_period,
            action_space=gym.spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32),
            observation_space=gym.spaces.Dict(spaces),
            reward=self._reward,
            action_port_id=ACTION_PORT,
            observation_port_id=OBSERVATION_PORT,
            render_rgb_port_id=RENDER_PORT if render_mode == "rgb_array" else None,
            render_mode=render_mode,
            hardware=True,  # no SetRandomContext after the factory: it set the scene's initial state
        )
        self.render_mode = render_mode
        self.metadata = {"render_modes": list(RENDER_MODES), "render_fps": round(1.0 / self.control_period)}
        # drake 1.51's DrakeGymEnv drops the info_handler argument (`if info_handler is callable(...)`).
        self.info_handler = self._info

    # -- the scene and its diagram -----------------------------------------------------------------------------
    def _make_simulator(self, generator) -> Simulator:
        """DrakeGymEnv's simulator factory: the diagram of the pending scene and a Simulator whose Context holds
        the scene's initial state, instruction and scene parameters (before DrakeGymEnv calls Initialize)."""
        scene = self._next_scene
        if scene is None:
            raise RuntimeError("RoverGymEnv: reset() sets the scene before the simulator is made")
        key = _structure_key(scene)
        built = self._cache.get(key)
        if built is None:
            built = build_env_diagram(self.task, scene, scenario=self._scenario, privileged=self.privileged)
            built.simulator = Simulator(built.diagram)
            self._cache[key] = built
            self.stats["builds"] += 1
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
            self.stats["reuses"] += 1
        # A reused diagram keeps its Simulator and Context: VTK renders a few pixels differently in a second
        # Context of the same diagram (its own render-engine clone), so a fresh Context would break
        # "same seed, same observation". SetDefaultContext is what CreateDefaultContext does after allocating.
        simulator = built.simulator
        context = simulator.get_mutable_context()
        context.SetTime(0.0)
        built.diagram.SetDefaultContext(context)
        self.task.set_initial_state(built.plant, built.plant.GetMyMutableContextFromRoot(context), scene)
        built.observation.set_instruction(built.observation.GetMyMutableContextFromRoot(context), scene.instruction)
        if built.privileged is not None:
            built.privileged.set_scene(built.privileged.GetMyMutableContextFromRoot(context), scene)
        self._built = built
        return simulator

    def _plant_context(self):
        return self._built.plant.GetMyContextFromRoot(self.simulator.get_context())

    # -- gymnasium API -----------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts the episode of scene seed `seed` (`task.sample_scene(seed, condition)`, exactly); `seed=None`
        draws the next scene seed from the env's `np_random` within the `seed_range` (default "train")."""
        if options:
            raise ValueError(f"reset() takes no options (got {sorted(options)}); the scene comes from `seed`")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ValueError(f"seed must be None or a non-negative integer scene seed, got {seed!r}")
        gym.Env.reset(self, seed=seed)  # seeds np_random (DrakeGymEnv.reset below does the same again)
        scene_seed = int(self.np_random.integers(*self._seed_range)) if seed is None else int(seed)
        self._next_scene = self.task.sample_scene(scene_seed, self.condition)
        self.scene, self.scene_seed = self._next_scene, scene_seed
        self._steps = 0
        self._success = False
        obs, info = super().reset(seed=seed, options=options)
        return self._gym_obs(obs), info

    def step(self, action):
        """One control tick. `action` is [dx, dy, dz, drx, dry, drz, g] (docs/interfaces.md): entries outside
        [-1, 1] are clipped; NaN/inf or a shape other than (7,) raise ValueError before anything reaches the
        robot."""
        from rover_drake.station import validate_action

        if self.simulator is None:
            raise RuntimeError("call reset() before step()")
        a = validate_action(action, name="gym action")  # float64 (7,), clipped
        self._steps += 1  # before DrakeGymEnv.step: its info handler reports the step count
        obs, reward, _, truncated, info = super().step(a)
        if not info:  # the simulator raised: DrakeGymEnv returned the previous observation and an empty info
            info = self._info(self.simulator)
            info["sim_error"] = True
        terminated = bool(info["success"] or info["failed"])
        truncated = bool(truncated or (not terminated and self._steps >= self.max_steps))
        return self._gym_obs(obs), float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called on an env made with render_mode=None; pass render_mode='rgb_array'")
            return None
        return np.array(super().render(), dtype=np.uint8, copy=True)

    def close(self) -> None:
        self.simulator = None
        self._built = None
        self._cache.clear()
        super().close()

    # -- reward, info, observation -----------------------------------------------------------------------------
    def _reward(self, system, context) -> float:
        self._success = bool(self.task.success(self._built.plant, self._built.plant.GetMyContextFromRoot(context),
                                               self.scene))
        return 1.0 if self._success else 0.0

    def _info(self, simulator) -> dict:
        context = simulator.get_context()
        plant_context = self._built.plant.GetMyContextFromRoot(context)
        info = {
            "task": self.task.name, "condition": self.condition, "seed": int(self.scene_seed),
            OBS_INSTRUCTION: self.scene.instruction, OBS_TIME: float(context.get_time()), "step": int(self._steps),
            "success": bool(self.task.success(self._built.plant, plant_context, self.scene)),
            "failed": bool(self.task.failed(self._built.plant, plant_context, self.scene)),
        }
        if self.privileged:
            full = self.observation_port.Eval(context)
            info[OBS_PRIVILEGED] = copy.deepcopy(full[OBS_PRIVILEGED])
        return info

    @staticmethod
    def _gym_obs(full: dict) -> dict:
        """The gym observation: fresh copies of the images and state (the dict's other keys go to `info`)."""
        return {k: np.array(full[k], copy=True) for k in GYM_OBS_KEYS}


def make_env(task: str = "pick_place", condition: str = "seen", *, render_mode: str | None = None,
             time_limit: float | None = None, privileged: bool = False, scenario: Any = None,
             seed_range: str = "train", diagram_cache: int = 2) -> RoverGymEnv:
    """A `pydrake.gym.DrakeGymEnv` (RoverGymEnv) over the station for `task` under `condition`.

    Spaces: observation Dict(`overhead`, `wrist`: uint8 Box [H, W, 3]; `state`: float32 Box [8]); action float32
    Box [-1, 1]^7 (out-of-range entries are clipped, NaN/inf raise ValueError). One step = one control tick.
    Reward 1.0 on a step that ends in success, else 0.0. `terminated` on success or failure (`task.failed`);
    `truncated` after `time_limit` seconds of control ticks (default: the task's time limit).
    `info`: task, condition, seed, instruction, time, step, success, failed, and, with `privileged=True`, the
    `privileged` dict (object poses, the scene) for scripted policies only: learned policies must not read it.
    `render_mode="rgb_array"` makes `render()` return the overhead image. `seed_range` is where `reset(seed=None)`
    draws scene seeds; `diagram_cache` is how many built diagrams are kept for reuse.
    Unknown task or condition names raise ValueError.
    """
    return RoverGymEnv(task, condition, render_mode=render_mode, time_limit=time_limit, privileged=privileged,
                       scenario=scenario, seed_range=seed_range, diagram_cache=diagram_cache)
