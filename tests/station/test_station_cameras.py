"""Cameras: the configured shape, real content, the wrist view follows the arm, and the picture helper."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from rover_drake.station import build_station, load_scenario
from rover_drake.station.pictures import render_cameras
from station_helpers import Stepper


@pytest.fixture(scope="module")
def station():
    return build_station(load_scenario(data="cameras:\n  overhead:\n    width: 96\n    height: 72\n"))


def rgb(station, context, name):
    return np.array(station.GetOutputPort(f"{name}.rgb_image").Eval(context).data[:, :, :3])


def test_images_have_configured_shape_and_content(station):
    context = station.CreateDefaultContext()
    overhead, wrist = rgb(station, context, "overhead"), rgb(station, context, "wrist")
    assert overhead.shape == (72, 96, 3) and overhead.dtype == np.uint8
    assert wrist.shape == (128, 128, 3) and wrist.dtype == np.uint8
    for image in (overhead, wrist):
        assert image.std() > 10  # not blank, not one flat colour
        assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20
    # The overhead camera sees the white arm links and the wooden table top.
    white = np.all(overhead > 200, axis=-1).mean()
    wood = ((overhead[..., 0] > overhead[..., 2] + 40) & (overhead[..., 1] > overhead[..., 2] + 15)).mean()
    assert white > 0.01 and wood > 0.15


def test_wrist_view_changes_when_the_arm_moves(station):
    simulator = Simulator(station)
    simulator.Initialize()
    s = Stepper(station, simulator)
    before_wrist, before_overhead = rgb(station, s.context, "wrist"), rgb(station, s.context, "overhead")
    s.run([0, 0, 0, 0, 0, 0, -1], 2)
    still = rgb(station, s.context, "wrist")
    assert np.abs(still.astype(int) - before_wrist).mean() < 1.0  # holding still: the same view
    s.run([0, 1, 0, 0, 0, 1, -1], 6)  # sideways and turning
    moved_wrist, moved_overhead = rgb(station, s.context, "wrist"), rgb(station, s.context, "overhead")
    assert np.abs(moved_wrist.astype(int) - before_wrist).mean() > 5.0
    assert np.abs(moved_overhead.astype(int) - before_overhead).mean() > 0.2  # the arm moved in the scene


def test_render_cameras_at_picture_size():
    images = render_cameras(width=80, height=60, settle_time=0.0)
    assert set(images) == {"overhead", "wrist"}
    assert all(image.shape == (60, 80, 3) for image in images.values())
    with pytest.raises(ValueError, match="positive"):
        render_cameras(width=0, height=60)
