"""Validation metrics: pairwise accuracy, cosine alignment, angle error, Spearman monotonicity."""

from __future__ import annotations

import numpy as np
import torch

from rover_drake.stats import spearman

from .losses import preference_mask


def pairwise_accuracy(rewards: torch.Tensor, dist: torch.Tensor) -> float:
    """Fraction of ordered pairs (i closer to the expert than j) where r_i > r_j. [B, K] each."""
    mask = preference_mask(dist)
    correct = (rewards.unsqueeze(2) > rewards.unsqueeze(1)) & mask
    return float(correct.sum()) / max(int(mask.sum()), 1)


def cosine_alignment(pred: torch.Tensor, target: torch.Tensor) -> float:
    """Mean <u_hat, u_gt> over all actions."""
    return float((pred * target).sum(-1).mean())


def angle_error_deg(pred: torch.Tensor, target: torch.Tensor) -> float:
    """Mean angle between predicted and true directions, in degrees."""
    cos = (pred * target).sum(-1).clamp(-1.0, 1.0)
    return float(torch.rad2deg(torch.acos(cos)).mean())


def monotonicity(rewards: torch.Tensor, dist: torch.Tensor) -> float:
    """Mean per-observation Spearman correlation between score and closeness (-distance) to the expert, [B, K]
    each (`rover_drake.stats.spearman` row by row).

    1 means the score falls strictly with distance; constant scores count as 0."""
    r = rewards.detach().double().cpu().numpy()
    d = dist.detach().double().cpu().numpy()
    r, d = r.reshape(-1, r.shape[-1]), d.reshape(-1, d.shape[-1])
    rho = np.array([spearman(r_i, -d_i) for r_i, d_i in zip(r, d)])
    return float(np.nan_to_num(rho, nan=0.0).mean())
