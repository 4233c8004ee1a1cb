"""The one episode runner: steps a built loop (`rover_drake.systems.loop.build_loop`) tick by tick.

At every control tick k the runner advances the simulator to k * dt (the pre-update Context), checks the task's
success and failure predicates, pulls the selector's diagnostics (which computes the tick's selection once; the
update event reuses it), optionally records the observation and the executed action, and goes on. The episode ends
on success, on failure (an object off the table is a failure, not an exception) or at the task's time limit. The
same loop and seed give the same episode.

Two things the runner does for long runs: it collects the Diagrams of loops dropped since the last episode
(`rover_drake.systems.loop.collect_dropped_loops`), so that a process running episode after episode keeps a flat
memory; and it counts the ticks where a differential IK saturates (`ik_stuck_ticks`, read from the IK integrators'
status state) instead of letting Drake log a warning pair per such tick (`quiet_ik_status`).
"""

from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from pydrake.systems.analysis import Simulator

from rover_drake.data.format import OBJECT_POSE_SPECS
from rover_drake.interfaces import CAMERAS, OBS_STATE, OBS_TIME

TIMING_KEYS = ("render", "policy", "pre_encode", "expand", "score", "total")


IK_LOG_PREFIX = "Differential IK started"  # Drake's status-change warnings ("returning status", "finding again")


class _DropIkStatus(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith(IK_LOG_PREFIX)


@contextlib.contextmanager
def quiet_ik_status():
    """Inside: Drake's differential-IK status warnings are not logged (the runner counts them as
    `ik_stuck_ticks`); Drake's other messages and the caller's logging setup are untouched.

    pydrake routes Drake's C++ log to the Python logger "drake": a filter on that logger drops the IK lines and is
    removed on exit. After `pydrake.common.use_native_cpp_logging()` C++ writes to stderr itself; then Drake's log
    threshold is raised to errors inside and the previous one restored on exit."""
    logger = logging.getLogger("drake")
    if getattr(logger, "_tied_to_spdlog", False):
        dropper = _DropIkStatus()
        logger.addFilter(dropper)
        try:
            yield
        finally:
            logger.removeFilter(dropper)
        return
    from pydrake.common import _set_log_level

    previous = _set_log_level("err")
    try:
        yield
    finally:
        _set_log_level(previous)


def _ik_integrators(diagram) -> list:
    """Every DifferentialInverseKinematicsIntegrator in `diagram`, nested Diagrams included."""
    from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsIntegrator

    found, todo = [], [diagram]
    while todo:
        system = todo.pop()
        if isinstance(system, DifferentialInverseKinematicsIntegrator):
            found.append(system)
        elif hasattr(system, "GetSystems"):
            todo.extend(system.GetSystems())
    return found


class IkStatusWatch:
    """Watches the differential-IK integrators of a root Context after every simulator step (a Simulator monitor)
    and says whether any reported a status other than kSolutionFound since the last `take()`.

    The integrator keeps its last status (DifferentialInverseKinematicsStatus as a number) in discrete state group
    1; the warning Drake logs is about a change of that value. It holds the subsystem Contexts only; the runner
    clears the monitor when the episode ends (a monitor kept in the C++ Simulator would pin them)."""

    STATUS_GROUP = 1

    def __init__(self, diagram, context) -> None:
        self._contexts = [s.GetMyContextFromRoot(context) for s in _ik_integrators(diagram)]
        self._contexts = [c for c in self._contexts if c.num_discrete_state_groups() > self.STATUS_GROUP]
        self._bad = False

    def __call__(self, root_context) -> None:
        if not self._bad:
            for c in self._contexts:
                if c.get_discrete_state(self.STATUS_GROUP).GetAtIndex(0) != 0.0:
                    self._bad = True
                    break

    def take(self) -> bool:
        bad, self._bad = self._bad, False
        return bad


@dataclass
class EpisodeResult:
    """What one episode did (`as_dict` gives the JSON-ready summary). `record` holds the per-tick arrays of the
    episode format (rover_drake/data) when the episode ran with `record=True`, else it is empty."""

    task: str
    condition: str
    seed: int
    scene: Any
    success: bool
    failed: bool
    steps: int  # control ticks whose action ran
    sim_s: float
    wall_s: float
    tick_ms: dict = field(default_factory=dict)  # mean per selection tick: render, policy, pre_encode, ...
    selections: int = 0  # ticks that made a fresh selection (what tick_ms averages over)
    counters: dict = field(default_factory=dict)  # the selector's cumulative counters (fallbacks and events)
    ik_stuck_ticks: int = 0  # control ticks in which an arm's differential IK found no solution or was stuck
    rover: bool = True
    N: int = 1
    M: int = 0
    mode: str = "dg"
    record: dict = field(default_factory=dict)

    @property
    def instruction(self) -> str:
        return self.scene.instruction

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")

    @property
    def image_size(self) -> tuple[int, int] | None:
        return tuple(int(v) for v in self.record["overhead"].shape[1:3]) if "overhead" in self.record else None

    def as_dict(self) -> dict:
        return {"success": bool(self.success), "failed": bool(self.failed), "steps": int(self.steps),
                "sim_s": round(self.sim_s, 4), "wall_s": round(self.wall_s, 4),
                "real_time_factor": round(self.real_time_factor, 4),
                "tick_ms": {k: round(v, 3) for k, v in self.tick_ms.items()}, "counters": dict(self.counters),
                "ik_stuck_ticks": int(self.ik_stuck_ticks), "rover": self.rover, "N": self.N, "M": self.M,
                "mode": self.mode if self.rover else "none"}


def run_episode(
    loop: Any,
    seed: int = 0,
    *,
    max_steps: int | None = None,
    stop_on_success: bool = True,
    stop_on_failure: bool = True,
    record: bool = False,
    expert_labels: bool = False,
    rise_first_labels: bool = True,
    on_tick: Callable[[int, Any, Any], None] | None = None,
    simulator: Simulator | None = None,
    realtime_rate: float = 0.0,
    progress: bool = False,
) -> EpisodeResult:
    """Runs one episode of `loop` (a RoVerLoop) with `seed` and returns what it did.

    `max_steps` caps the ticks (default: the task's time limit). `record=True` keeps every tick's observation
    (both images, state, time) and executed action in `result.record`, in the episode format of rover_drake/data,
    and, where the observation carries `privileged`, every scene object's position and yaw (`object_xyz`,
    `object_yaw`, in `scene.objects` order). `expert_labels=True` records, instead of the executed action, the
    scripted expert's action at the state the tick starts from (the observation must carry `privileged`, as it does
    for scripted policies): with a noisy executor these are DART-style demonstrations, expert corrections at states
    off the expert's own path.
    `rise_first_labels=False` labels with the expert's `rise_first=False` action (it moves across while rising).
    `on_tick(k, loop, context)` is called at each tick time before the tick's action runs (e.g. to record the
    cameras from `loop.diagram` outputs). `progress` shows a tqdm bar over the ticks on stderr.
    `simulator`: a Simulator of `loop.diagram` to step (default: a fresh one); its monitor is kept (the runner's
    own IK watch runs beside it for the episode).
    `result.ik_stuck_ticks` counts the ticks in which an arm's differential IK saturated (Drake's per-change
    warnings about it are not logged during the episode, see `quiet_ik_status`).
    """
    from rover_drake.systems.loop import collect_dropped_loops

    collect_dropped_loops()  # the Diagrams of loops dropped since the last episode (see systems/loop.py)
    dt = loop.control_period
    if max_steps is None:
        max_steps = int(round(float(getattr(loop.task, "time_limit", 20.0)) / dt))
    if record and not loop.observation_system.has_cameras:
        raise ValueError("record=True needs a loop with cameras: the episode format stores both camera images")
    if simulator is None:
        simulator = Simulator(loop.diagram)
    simulator.set_target_realtime_rate(realtime_rate)
    context = simulator.get_mutable_context()
    loop.reset(context, seed)
    watch = IkStatusWatch(loop.diagram, context)
    user_monitor = simulator.get_monitor()

    def monitor(root_context):
        watch(root_context)
        return user_monitor(root_context) if user_monitor is not None else None

    simulator.set_monitor(monitor)
    ik_stuck = 0
    try:
        with quiet_ik_status():
            simulator.Initialize()
            plant_context = loop.plant.GetMyContextFromRoot(context)
            diag_port = loop.diagram.GetOutputPort("diagnostics")
            obs_port = loop.diagram.GetOutputPort("observation")
            rec: dict[str, list] = {k: [] for k in (*CAMERAS, OBS_STATE, "action", OBS_TIME, *OBJECT_POSE_SPECS)}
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
                ik_stuck += watch.take()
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
                if record:
                    obs = obs_port.Eval(context)
                    for key in (*CAMERAS, OBS_STATE, OBS_TIME):
                        rec[key].append(np.array(obs[key]))
                    if expert_labels and "privileged" not in obs:
                        raise ValueError("expert_labels=True needs obs['privileged'] (a scripted policy, or "
                                         "build_loop(..., privileged=True))")
                    label = (loop.task.expert_action(obs["privileged"]["scene"], obs, rise_first=rise_first_labels)
                             if expert_labels else diag.action)
                    rec["action"].append(np.asarray(label, dtype=np.float32))
                    if "privileged" in obs:  # every scene object's pose now: labels for learners, no policy input
                        states = obs["privileged"]["objects"]
                        rec["object_xyz"].append([states[o.name]["position"] for o in loop.scene.objects])
                        rec["object_yaw"].append([states[o.name]["rpy"][2] for o in loop.scene.objects])
                if on_tick is not None:
                    on_tick(k, loop, context)
                steps = k + 1
            else:
                simulator.AdvanceTo(max_steps * dt)
                ik_stuck += watch.take()
                success = bool(loop.task.success(loop.plant, plant_context, loop.scene))
                failed = bool(loop.task.failed(loop.plant, plant_context, loop.scene))
            wall = time.perf_counter() - wall0
            if bar is not None:
                bar.close()
    finally:  # the monitor holds the episode's Contexts: a C++-held closure the collector cannot see
        if user_monitor is not None:
            simulator.set_monitor(user_monitor)
        else:
            simulator.clear_monitor()
    diag = loop.selector.last_diagnostics(loop.selector.GetMyContextFromRoot(context))
    cfg = loop.config
    result = EpisodeResult(
        task=loop.task.name, condition=loop.scene.condition, seed=int(seed), scene=loop.scene, success=success,
        failed=failed, steps=steps, sim_s=float(context.get_time()), wall_s=wall,
        tick_ms={k: v / max(n_select, 1) for k, v in sums.items()}, selections=n_select,
        counters=dict(diag.counters), ik_stuck_ticks=ik_stuck,
        rover=loop.rover, N=cfg.num_proposals, M=cfg.num_expansions, mode=cfg.mode,
    )
    if record and rec["action"]:
        result.record = {
            **{cam: np.stack(rec[cam]) for cam in CAMERAS},
            OBS_STATE: np.stack(rec[OBS_STATE]).astype(np.float32), "action": np.stack(rec["action"]),
            OBS_TIME: np.asarray(rec[OBS_TIME], dtype=np.float64),
        }
        if rec["object_xyz"]:
            result.record.update({k: np.asarray(rec[k], dtype=np.float32) for k in OBJECT_POSE_SPECS})
    return result


DART_NOISE_DIMS = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 1.0])  # x, y, z, roll, pitch, yaw: see run_expert_episode


def run_expert_episode(task, condition: str = "seen", seed: int = 0, *, render: bool = True, record: bool = False,
                       max_steps: int | None = None, scenario: Any = None, meshcat: Any = None,
                       action_noise: float = 0.0) -> EpisodeResult:
    """The task's scripted expert on the scene of `seed`: a base-only loop through `run_episode`.

    `render=False` leaves the cameras out (the experts do not look at them; several times faster).
    `action_noise` > 0 executes the expert's action plus N(0, action_noise^2) noise on x, y, z and yaw and records
    the clean expert action at every visited state (DART, Laskey et al. 2017): demonstrations that show how to
    recover. Roll and pitch stay noise-free: the expert keeps the gripper level and so does a policy trained on it,
    so tilt corrections would teach a mistake the policy never makes (and their labels dwarf the demonstrations'
    roll/pitch range, +-0.04, in the action normalization).
    """
    from rover_drake.policies import ScriptedNoisyPolicy
    from rover_drake.systems.loop import build_loop
    from rover_drake.tasks import get_task

    if isinstance(task, str):
        task = get_task(task)
    if record and not render:
        raise ValueError("record=True needs render=True: the episode format stores both camera images")
    scene = task.sample_scene(seed, condition)
    if not (np.isfinite(action_noise) and action_noise >= 0):
        raise ValueError(f"action_noise must be a finite number >= 0, got {action_noise!r}")
    noise = action_noise * DART_NOISE_DIMS
    loop = build_loop(task, scene, policy=ScriptedNoisyPolicy(task, pose_noise=noise), rover=False,
                      scenario=scenario, meshcat=meshcat, cameras=render)
    return run_episode(loop, seed=seed, max_steps=max_steps, record=record, expert_labels=action_noise > 0)


def run_policy_episode(task, policy: Any, condition: str = "seen", seed: int = 0, *, record: bool = True,
                       max_steps: int | None = None, scenario: Any = None,
                       rise_first_labels: bool = True, prm: Any = None, config: Any = None) -> EpisodeResult:
    """A learned base policy alone (its first proposal executes, as `base` does) on the scene of `seed`, with the
    scripted expert's action recorded at every visited state: DAgger-style labels (Ross et al. 2011) on the states
    the policy itself reaches, including those after its own mistakes, which expert demonstrations never visit.
    `rise_first_labels=False`: labels without the expert's rise-first rule (see `run_episode`).
    `prm` (with `config`, default TtsConfig()): RoVer executes instead, the policy's proposals ranked and expanded by
    that PRM, so the labels come from the states the verifier's own choices lead to."""
    from rover_drake.systems.loop import build_loop
    from rover_drake.tasks import get_task

    if isinstance(task, str):
        task = get_task(task)
    scene = task.sample_scene(seed, condition)
    loop = build_loop(task, scene, policy=policy, prm=prm, config=config, rover=prm is not None, scenario=scenario,
                      privileged=True)
    return run_episode(loop, seed=seed, max_steps=max_steps, record=record, expert_labels=True,
                       rise_first_labels=rise_first_labels)
