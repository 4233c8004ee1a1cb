"""Shared helpers of the PRM tests."""

import numpy as np
import pytest
import torch

from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm


def make_obs(config: PrmConfig, seed: int = 0, instruction: str = "put the red block in the bowl") -> dict:
    rng = np.random.default_rng(seed)
    s = config.image_size
    state = np.concatenate([rng.uniform(-1, 1, 6), [1.0, 0.0]]).astype(np.float32)
    return {"overhead": rng.integers(0, 256, (s, s, 3), dtype=np.uint8),
            "wrist": rng.integers(0, 256, (s, s, 3), dtype=np.uint8),
            "state": state, "instruction": instruction, "time": 0.0}


def sharpen(model: RoVerPrm, scale: float = 0.3, seed: int = 0) -> RoVerPrm:
    """Perturb every weight so rewards and directions vary strongly across candidates (a freshly initialised
    model scores all candidates almost alike, which would make agreement tests too easy to pass)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if p.ndim >= 2 or "query" in name:
                p.add_(scale * torch.randn(p.shape, generator=g) / max(1.0, p.shape[-1] ** 0.5) * 4)
    return model
