"""Test-time-scaling math (no Drake): cone and Gaussian expansion, gripper vote, frame conversion, selection."""

from rover_drake.interfaces import ACTION_DIM, POSE_DIM
from rover_drake.tts.config import MODES, TtsConfig
from rover_drake.tts.expansion import cone_sample, expand_proposals, gaussian_sample, split_budget
from rover_drake.tts.frames import local_to_world, state_rotation, world_to_local
from rover_drake.tts.gripper import apply_gripper, gripper_vote
from rover_drake.tts.pool import CandidatePool, clip_pose
from rover_drake.tts.rover import FALLBACK_HOLD, TtsResult, hold_action, rover_select
from rover_drake.tts.selection import (
    FALLBACK_BEST_FINITE,
    FALLBACK_FIRST_PROPOSAL,
    FALLBACK_NONE,
    select_best,
)

__all__ = [
    "ACTION_DIM", "POSE_DIM", "MODES", "TtsConfig", "cone_sample", "gaussian_sample", "expand_proposals",
    "split_budget", "local_to_world", "world_to_local", "state_rotation", "gripper_vote",
    "apply_gripper", "rover_select", "CandidatePool", "clip_pose", "TtsResult", "hold_action", "select_best",
    "FALLBACK_NONE",
    "FALLBACK_BEST_FINITE", "FALLBACK_FIRST_PROPOSAL", "FALLBACK_HOLD",
]
