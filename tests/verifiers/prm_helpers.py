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


def train_on_biased_proposals(**overrides) -> dict:
    """A tiny PRM trained for 3 epochs on synthetic ticks whose 8 recorded proposals share a bias of 0.3 per pose
    axis (so their mean is far from the expert); returns the last epoch's metrics on 160 held-out ticks."""
    from rover_drake.verifiers.prm.dataset import synthetic_steps
    from rover_drake.verifiers.prm.train import train_prm

    cfg = PrmConfig.preset("tiny", epochs=3, batch_size=64, lr=4e-3, resampler_latents=1, k_adapt=1.0, **overrides)
    data = synthetic_steps(2400, image_size=cfg.image_size, seed=5)
    rng = np.random.default_rng(0)
    props = np.repeat(data.action[:, None].copy(), 8, axis=1)
    props[..., :6] = np.clip(props[..., :6] + 0.3 + rng.normal(0, 0.15, (len(data), 8, 6)), -1, 1)
    data.proposals = props.astype(np.float32)
    train, val = data.split_by_episode(0.1, seed=0)
    return train_prm(cfg, train, val.subset(np.arange(160)), progress=False).history[-1]
