"""Shared helpers for the station tests: a scenario with a free test block, and a stepper."""

from pathlib import Path

import numpy as np

from rover_drake.station.scenario import DEFAULT_SCENARIO_FILE, load_scenario

BLOCK_SDF = Path(__file__).with_name("block.sdf").resolve()
BLOCK_XYZ = (0.45, -0.2, 0.77)  # on the table (top at 0.75), under the right gripper's initial pose


def scenario_with_block():
    """The default scenario plus a free 4 cm block, added through the scenario's model directives."""
    block = f"""- add_model:
    name: block
    file: file://{BLOCK_SDF}
    default_free_body_pose:
      block:
        translation: [{BLOCK_XYZ[0]}, {BLOCK_XYZ[1]}, {BLOCK_XYZ[2]}]
cameras:"""
    text = DEFAULT_SCENARIO_FILE.read_text().replace("directives: []\ncameras:", "directives:\n" + block, 1)
    return load_scenario(data=text)


class Stepper:
    """Steps a station one control tick at a time with a fixed action on `right.action`."""

    def __init__(self, station, simulator, period=0.1):
        self.station, self.simulator, self.period = station, simulator, period
        self.context = simulator.get_mutable_context()
        self.port = station.GetInputPort("right.action")

    def run(self, action, ticks=1):
        for _ in range(ticks):
            self.port.FixValue(self.context, np.asarray(action, dtype=float))
            # Advance to the next tick as k * period, the float Drake's periodic events use; adding 0.1 to the
            # time instead drifts by an ulp per tick and lets a tick slip inside the wrong AdvanceTo.
            k = round(self.context.get_time() / self.period)
            self.simulator.AdvanceTo((k + 1) * self.period)

    def state(self):
        return self.station.GetOutputPort("right.state").Eval(self.context).copy()

