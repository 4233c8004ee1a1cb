"""The RoVer process reward model: config presets, encoders, the model with its per-tick perception cache,
anchor-centered sampling, losses, metrics and training. Import the submodules directly; they are light except
`modeling_prm` and `train` (torch)."""

__all__ = ["PrmConfig", "RoVerPrm", "PerceptionCache"]


def __getattr__(name):  # lazy, so `import rover_drake.verifiers.prm.sampling` stays cheap
    if name == "PrmConfig":
        from .configuration_prm import PrmConfig
        return PrmConfig
    if name in ("RoVerPrm", "PerceptionCache"):
        from . import modeling_prm
        return getattr(modeling_prm, name)
    raise AttributeError(name)
