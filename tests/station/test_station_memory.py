"""Building and deleting the station frees it: the soak builds one per episode, back to back.

Before rover_drake/station/lifetime.py's fixes each build kept about 16 MB (the whole Diagram: plant, SceneGraph,
VTK renderer) because its Python LeafSystems sat in reference cycles the collector could not break; after them a
build keeps ~0.01 MB.
"""

import gc

import numpy as np

from rover_drake.station import build_station, load_scenario
from rover_drake.station.arm_state import ArmStateReporter
from rover_drake.station.ee_target import EndEffectorTarget

# Leaking builds kept ~16 MB each, fixed ones ~0.01 MB: 3 MB is far from both and above allocator noise.
MAX_MB_PER_BUILD = 3.0


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def build_and_delete():
    station = build_station(load_scenario())
    station.CreateDefaultContext()
    del station
    gc.collect()


def alive(cls) -> int:
    return sum(type(o) is cls for o in gc.get_objects())


def test_deleted_stations_leave_no_systems_behind():
    gc.collect()
    before = alive(EndEffectorTarget), alive(ArmStateReporter)
    for _ in range(2):
        build_and_delete()
    assert (alive(EndEffectorTarget), alive(ArmStateReporter)) == before


def test_rss_per_build_stays_flat():
    for _ in range(2):  # warm up: first-use caches (parsers, VTK, numpy) grow RSS once
        build_and_delete()
    rss = [rss_mb()]
    for _ in range(6):
        build_and_delete()
        rss.append(rss_mb())
    slope = np.polyfit(np.arange(len(rss)), rss, 1)[0]  # MB per build
    assert slope < MAX_MB_PER_BUILD, f"each station build keeps {slope:.1f} MB (RSS {np.round(rss, 1).tolist()})"
