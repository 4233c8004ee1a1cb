"""Drake systems for RoVer: PolicySystem, PrmSystem, RoVerSelector (one per file), and the loop builder."""

from rover_drake.systems.common import Diagnostics, PrmHandle, Proposals
from rover_drake.systems.arm_observation import ArmObservation
from rover_drake.systems.loop import EpisodeSummary, RoverLoop, build_loop, default_prm, run_loop_episode
from rover_drake.systems.policy_system import PolicySystem
from rover_drake.systems.privileged_system import PrivilegedObservation
from rover_drake.systems.prm_system import PrmSystem
from rover_drake.systems.rover_selector import RoVerSelector

__all__ = ["PolicySystem", "PrmSystem", "RoVerSelector", "PrivilegedObservation", "ArmObservation", "Proposals",
           "PrmHandle", "Diagnostics", "build_loop", "run_loop_episode", "RoverLoop", "EpisodeSummary", "default_prm"]
