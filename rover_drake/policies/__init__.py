"""Base policies: the protocol RoVer expects, a scripted noisy policy for tests and demos, and a learned
Diffusion Policy (`DiffusionPolicy`, imported lazily: it needs torch and diffusers)."""

from rover_drake.policies.base import BasePolicy, as_chunks, check_policy
from rover_drake.policies.scripted import ScriptedNoisyPolicy

__all__ = ["BasePolicy", "DiffusionPolicy", "ScriptedNoisyPolicy", "as_chunks", "check_policy"]


def __getattr__(name):
    if name == "DiffusionPolicy":
        from rover_drake.policies.diffusion import DiffusionPolicy

        return DiffusionPolicy
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
