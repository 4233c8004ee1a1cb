"""Drake systems for RoVer (one per file: ObservationSystem, PolicySystem, PrmSystem, RoVerSelector,
PrivilegedObservation, ArmObservation), the values on their ports, and the loop builder (wiring only)."""

from rover_drake.systems.arm_observation import ArmObservation
from rover_drake.systems.loop import RoVerLoop, build_loop, connect_observation
from rover_drake.systems.observation_system import ObservationSystem
from rover_drake.systems.policy_system import PolicySystem
from rover_drake.systems.privileged_system import PrivilegedObservation
from rover_drake.systems.prm_system import PrmSystem
from rover_drake.systems.rover_selector import RoVerSelector
from rover_drake.systems.values import Diagnostics, PrmHandle, Proposals

__all__ = ["ObservationSystem", "PolicySystem", "PrmSystem", "RoVerSelector", "PrivilegedObservation",
           "ArmObservation", "Proposals", "PrmHandle", "Diagnostics", "build_loop", "connect_observation",
           "RoVerLoop"]
