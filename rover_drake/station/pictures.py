"""Pictures of the station's cameras, at a larger resolution than the policies see (docs/images/)."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
from pydrake.common.schema import Rotation, Transform
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import CameraConfig

from rover_drake.station.scenario import Scenario, load_scenario
from rover_drake.station.station import build_station


def look_at(eye, target) -> RotationMatrix:
    """The camera orientation (Drake's: +z forward, +x right, +y down) at `eye` looking at `target`, world up +z."""
    z = np.asarray(target, dtype=float) - np.asarray(eye, dtype=float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the view direction must not be vertical")
    x /= np.linalg.norm(x)
    return RotationMatrix(np.column_stack([x, np.cross(z, x), z]))


def side_view_camera(eye=(1.6, -1.3, 1.5), target=(0.3, 0.0, 0.95), fov_y: float = 50.0) -> CameraConfig:
    """A world-fixed camera showing the whole robot and table from the front right (for documentation)."""
    return CameraConfig(name="side", width=128, height=128, focal=CameraConfig.FovDegrees(y=fov_y),
                        renderer_name="vtk",
                        X_PB=Transform(base_frame="world", translation=np.asarray(eye, dtype=float),
                                       rotation=Rotation(RollPitchYaw(look_at(eye, target)))))


def _resized(config: CameraConfig, width: int, height: int) -> CameraConfig:
    # Keep the vertical field of view; square pixels give the wider image its wider horizontal view.
    fov_y = config.focal.y if config.focal.y is not None else config.focal.x
    out = copy.deepcopy(config)
    out.width, out.height = int(width), int(height)
    out.focal = CameraConfig.FovDegrees(y=float(fov_y))
    return out


def render_cameras(scenario: Scenario | None = None, width: int = 320, height: int = 240,
                   settle_time: float = 0.3, set_initial_state=None) -> dict[str, np.ndarray]:
    """RGB images (uint8 [height, width, 3]) of every camera of `scenario` after `settle_time` s of holding still.

    `set_initial_state(plant, plant_context)`, if given, runs before the simulation (e.g. a task placing objects).
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"width and height must be positive; got {width}x{height}")
    scenario = copy.deepcopy(scenario if scenario is not None else load_scenario())
    scenario.cameras = {name: _resized(c, width, height) for name, c in scenario.cameras.items()}
    station = build_station(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    if set_initial_state is not None:
        plant = station.GetSubsystemByName("plant")
        set_initial_state(plant, plant.GetMyMutableContextFromRoot(context))
    simulator.AdvanceTo(settle_time)
    return {name: np.array(station.GetOutputPort(f"{name}.rgb_image").Eval(context).data[:, :, :3])
            for name in scenario.cameras}


def save_camera_pictures(out_dir: str | Path = "docs/images", scenario: Scenario | None = None, width: int = 320,
                         height: int = 240, set_initial_state=None, side_view: bool = True) -> list[Path]:
    """Writes `{camera}.png` for each camera and `cameras.png` (side by side) into `out_dir`; returns the paths.

    With `side_view`, also `robot.png`: the whole station from the front right (a camera the policies never see).
    """
    import cv2  # only here: the station itself does not need OpenCV

    scenario = copy.deepcopy(scenario if scenario is not None else load_scenario())
    images = render_cameras(scenario, width, height, set_initial_state=set_initial_state)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, rgb in images.items():
        path = out / f"{name}.png"
        cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        paths.append(path)
    gap = np.full((height, 8, 3), 255, dtype=np.uint8)
    row = []
    for rgb in images.values():
        row += [rgb, gap]
    path = out / "cameras.png"
    cv2.imwrite(str(path), cv2.cvtColor(np.hstack(row[:-1]), cv2.COLOR_RGB2BGR))
    paths.append(path)
    if side_view:
        scenario.cameras = {"side": side_view_camera()}
        side = render_cameras(scenario, 2 * width, int(1.5 * height), set_initial_state=set_initial_state)["side"]
        path = out / "robot.png"
        cv2.imwrite(str(path), cv2.cvtColor(side, cv2.COLOR_RGB2BGR))
        paths.append(path)
    return paths
