"""Validation metrics: pairwise accuracy, cosine alignment, angle error, Spearman monotonicity."""

from __future__ import annotations

import math

import torch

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


def _ranks(x: torch.Tensor) -> torch.Tensor:
    """Ranks along the last axis with ties averaged. [..., n] -> float ranks [..., n]."""
    order = x.argsort(dim=-1)
    ranks = torch.empty_like(x, dtype=torch.float64)
    ranks.scatter_(-1, order, torch.arange(x.shape[-1], dtype=torch.float64, device=x.device).expand_as(x).clone())
    # average tied ranks (exact ties are rare with float scores; handled row by row)
    flat_x, flat_r = x.reshape(-1, x.shape[-1]), ranks.reshape(-1, x.shape[-1])
    for row in range(flat_x.shape[0]):
        vals, inverse, counts = torch.unique(flat_x[row], return_inverse=True, return_counts=True)
        if len(vals) < flat_x.shape[1]:
            sums = torch.zeros(len(vals), dtype=torch.float64, device=x.device).index_add_(0, inverse, flat_r[row])
            flat_r[row] = (sums / counts)[inverse]
    return flat_r.view_as(x)


def spearman(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Spearman rank correlation along the last axis. [..., n] each -> [...]; NaN where a row is constant."""
    rx, ry = _ranks(x), _ranks(y)
    rx = rx - rx.mean(-1, keepdim=True)
    ry = ry - ry.mean(-1, keepdim=True)
    den = (rx.pow(2).sum(-1) * ry.pow(2).sum(-1)).sqrt()
    return (rx * ry).sum(-1) / den.where(den > 0, torch.full_like(den, math.nan))


def monotonicity(rewards: torch.Tensor, dist: torch.Tensor) -> float:
    """Mean per-observation Spearman correlation between score and closeness (-distance) to the expert.

    1 means the score falls strictly with distance; constant scores count as 0."""
    rho = spearman(rewards.double(), -dist.double())
    return float(torch.nan_to_num(rho, nan=0.0).mean())
