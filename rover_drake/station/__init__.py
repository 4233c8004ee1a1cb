"""The dual-arm Drake station: scenario YAML, robot, per-arm differential IK, cameras (docs/interfaces.md)."""

from rover_drake.interfaces import (  # the action vocabulary the station speaks (defined in interfaces)
    ACTION_DIM,
    CONTROL_PERIOD,
    MAX_ROTATION_STEP,
    MAX_TRANSLATION_STEP,
    POSE_DIM,
)
from rover_drake.station.action import validate_action
from rover_drake.station.scenario import Scenario, load_scenario
from rover_drake.station.station import (
    RIGHT_WORKSPACE_X,
    RIGHT_WORKSPACE_Y,
    TABLE_CENTER_XY,
    TABLE_SIZE_XY,
    TABLE_TOP_Z,
    build_station,
    fix_action,
    get_plant,
    set_arm_positions,
)

__all__ = [
    "ACTION_DIM", "CONTROL_PERIOD", "MAX_ROTATION_STEP", "MAX_TRANSLATION_STEP", "POSE_DIM", "validate_action",
    "Scenario", "load_scenario", "build_station", "fix_action", "get_plant", "set_arm_positions",
    "TABLE_TOP_Z", "TABLE_CENTER_XY", "TABLE_SIZE_XY", "RIGHT_WORKSPACE_X", "RIGHT_WORKSPACE_Y",
]
