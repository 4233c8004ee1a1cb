"""The gripper closes on a free block through the scenario's directives, holds it while lifting, and lets go."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from rover_drake.station import build_station, get_plant
from station_helpers import BLOCK_XYZ, Stepper, scenario_with_block


@pytest.fixture(scope="module")
def station():
    return build_station(scenario_with_block())


def test_grasp_lift_and_release(station):
    simulator = Simulator(station)
    simulator.Initialize()
    s = Stepper(station, simulator)
    plant = get_plant(station)
    block = plant.GetBodyByName("block")
    plant_context = plant.GetMyContextFromRoot(s.context)

    def block_xyz():
        return plant.EvalBodyPoseInWorld(plant_context, block).translation().copy()

    s.run([0, 0, 0, 0, 0, 0, -1], 2)
    np.testing.assert_allclose(block_xyz(), BLOCK_XYZ, atol=2e-3)  # resting on the table
    # Down 17 cm onto the block: the TCP (between the pads) ends 1 cm above the block's centre.
    s.run([0, 0, -1, 0, 0, 0, -1], 8)
    s.run([0, 0, -0.5, 0, 0, 0, -1], 1)
    s.run([0, 0, 0, 0, 0, 0, -1], 3)
    assert s.state()[2] == pytest.approx(BLOCK_XYZ[2] + 0.01, abs=4e-3)
    s.run([0, 0, 0, 0, 0, 0, 1], 5)  # close
    width = station.GetOutputPort("right.gripper_width").Eval(s.context)[0]
    assert 0.035 < width < 0.045  # stopped by the 4 cm block, not closed through it
    np.testing.assert_array_equal(s.state()[6:], [0.0, 1.0])
    s.run([0, 0, 1, 0, 0, 0, 1], 10)  # lift 20 cm
    s.run([0, 0, 0, 0, 0, 0, 1], 10)  # hold for 1 s
    lifted = block_xyz()
    assert lifted[2] - BLOCK_XYZ[2] == pytest.approx(0.20, abs=0.015)
    assert np.linalg.norm(lifted[:2] - np.array(BLOCK_XYZ[:2])) < 0.01
    tcp = s.state()[:3]
    assert np.linalg.norm(lifted - tcp - np.array([0, 0, -0.01])) < 0.01  # still between the pads
    # Carry it sideways and release: it falls back onto the table.
    s.run([0, 1, 0, 0, 0, 0, 1], 5)
    s.run([0, 0, 0, 0, 0, 0, -1], 15)
    dropped = block_xyz()
    assert dropped[2] < BLOCK_XYZ[2] + 0.01
    assert dropped[1] - BLOCK_XYZ[1] == pytest.approx(0.10, abs=0.03)
