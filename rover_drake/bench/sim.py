"""`rover-drake bench sim`: the station's speed, with both cameras pulled at 10 Hz against none pulled.

Setting: the default scenario (both cameras 128x128 unless `--width/--height`), a trivial controller that moves the
right arm in a slow circle and, at each control tick, pulls the camera images (or, in the comparison run, pulls
nothing). Reports wall seconds per simulated second for both runs and their ratio, and the cost of one render per
camera (median over repeats, with the scene changed between renders so that nothing is served from a cache).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.sensors import ImageRgba8U


class CirclingCameraPuller(LeafSystem):
    """A trivial controller: circles the end effector (2 cm/tick peak) and, if `pull`, reads each camera per tick."""

    def __init__(self, camera_names: list[str], period: float, pull: bool):
        super().__init__()
        self._names = list(camera_names)
        self._pull = bool(pull)
        self._ports = [self.DeclareAbstractInputPort(f"{n}.rgb_image", AbstractValue.Make(ImageRgba8U()))
                       for n in self._names]
        self.DeclareVectorOutputPort("action", 7, self._calc_action, prerequisites_of_calc={self.time_ticket()})
        if self._pull:
            self.DeclarePeriodicPublishEvent(period, 0.0, self._pull_images)

    def _pull_images(self, context):
        for port in self._ports:
            port.Eval(context)

    def _calc_action(self, context, output: BasicVector):
        phase = 2.0 * np.pi * context.get_time() / 4.0
        output.SetFromVector([0.5 * np.cos(phase), 0.5 * np.sin(phase), 0.0, 0.0, 0.0, 0.0, -1.0])


def _build(scenario, pull: bool):
    from rover_drake.station import build_station

    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", build_station(scenario))
    names = list(scenario.cameras)
    puller = builder.AddNamedSystem("puller", CirclingCameraPuller(names, scenario.control_period, pull))
    for name in names:
        builder.Connect(station.GetOutputPort(f"{name}.rgb_image"), puller.GetInputPort(f"{name}.rgb_image"))
    builder.Connect(puller.GetOutputPort("action"), station.GetInputPort("right.action"))
    return builder.Build(), station


def _time_sim(scenario, pull: bool, sim_seconds: float) -> float:
    diagram, _ = _build(scenario, pull)
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(0.2)  # warm-up: first renders allocate GL buffers
    start = time.perf_counter()
    simulator.AdvanceTo(0.2 + sim_seconds)
    return (time.perf_counter() - start) / sim_seconds


def _time_renders(scenario, repeats: int) -> dict[str, float]:
    from rover_drake.station import build_station, get_plant

    station = build_station(scenario)
    context = station.CreateDefaultContext()
    plant = get_plant(station)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    right = plant.GetModelInstanceByName("right")
    q0 = plant.GetPositions(plant_context, right).copy()
    out = {}
    for name in scenario.cameras:
        port = station.GetOutputPort(f"{name}.rgb_image")
        port.Eval(context)  # warm-up
        samples = []
        for i in range(repeats):
            q = q0.copy()
            q[0] += 0.01 * (i % 2 + 1)  # move the arm: a new scene, so the image is rendered again
            plant.SetPositions(plant_context, right, q)
            start = time.perf_counter()
            port.Eval(context)
            samples.append(time.perf_counter() - start)
        out[name] = 1e3 * float(np.median(samples))
    return out


def bench_sim(sim_seconds: float = 5.0, render_repeats: int = 30, width: int | None = None,
              height: int | None = None, scenario=None) -> dict[str, Any]:
    """Times the station with cameras pulled at the control rate and without; returns the report dict."""
    from rover_drake.station import load_scenario

    if not sim_seconds > 0:
        raise ValueError(f"sim_seconds must be > 0; got {sim_seconds}")
    if render_repeats < 1:
        raise ValueError(f"render_repeats must be >= 1; got {render_repeats}")
    scenario = scenario if scenario is not None else load_scenario()
    for config in scenario.cameras.values():
        if width is not None:
            config.width = int(width)
        if height is not None:
            config.height = int(height)
    with_cameras = _time_sim(scenario, True, sim_seconds)
    without_cameras = _time_sim(scenario, False, sim_seconds)
    render_ms = _time_renders(scenario, render_repeats)
    return {
        "wall_s_per_sim_s": with_cameras,
        "wall_s_per_sim_s_no_cameras": without_cameras,
        "cameras_over_no_cameras": with_cameras / without_cameras,
        "real_time_factor": 1.0 / with_cameras,
        "render_ms": render_ms,
        "setting": {
            "sim_seconds": sim_seconds,
            "render_repeats": render_repeats,
            "control_period": scenario.control_period,
            "plant_time_step": scenario.plant_config.time_step,
            "contact_approximation": scenario.plant_config.discrete_contact_approximation,
            "ik_time_step": scenario.ik_time_step,
            "cameras": {n: [c.width, c.height] for n, c in scenario.cameras.items()},
        },
        "machine": _machine(),
    }


def _machine() -> dict:
    import pydrake

    from rover_drake.precision import cpu_model_name  # imports torch, so only when a report is written

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "cpu_model": cpu_model_name(),
        "torch_cpu_capability": _torch_cpu_capability(),
        "drake": getattr(pydrake, "__version__", None) or _dist_version("drake"),
    }


def _torch_cpu_capability() -> str:
    try:
        import torch

        return str(torch.backends.cpu.get_cpu_capability())
    except Exception:  # torch missing or too old to say
        return "unknown"


def _dist_version(name: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"


def format_report(report: dict[str, Any]) -> str:
    lines = [
        f"station, both cameras pulled at 10 Hz: {report['wall_s_per_sim_s']:.3f} wall s per sim s "
        f"(real-time factor {report['real_time_factor']:.2f})",
        f"station, no camera pulled:            {report['wall_s_per_sim_s_no_cameras']:.3f} wall s per sim s",
        f"ratio cameras / no cameras:           {report['cameras_over_no_cameras']:.2f}x",
    ]
    for name, ms in report["render_ms"].items():
        size = "x".join(str(v) for v in report["setting"]["cameras"][name])
        lines.append(f"render {name} ({size}):{' ' * max(1, 22 - len(name) - len(size))}{ms:.2f} ms")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", type=Path, default=None, help="write the report to this JSON file")
    parser.add_argument("--sim-seconds", type=float, default=5.0, help="simulated seconds per run (default 5)")
    parser.add_argument("--render-repeats", type=int, default=30, help="renders timed per camera (default 30)")
    parser.add_argument("--width", type=int, default=None, help="override every camera's width")
    parser.add_argument("--height", type=int, default=None, help="override every camera's height")


def run(args: argparse.Namespace) -> int:
    report = bench_sim(args.sim_seconds, args.render_repeats, args.width, args.height)
    print(format_report(report))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
