"""Base policies: the protocol RoVer expects, and a scripted noisy policy for tests and demos."""

from rover_drake.policies.base import BasePolicy, as_chunks, check_policy
from rover_drake.policies.scripted import ScriptedNoisyPolicy

__all__ = ["BasePolicy", "ScriptedNoisyPolicy", "as_chunks", "check_policy"]
