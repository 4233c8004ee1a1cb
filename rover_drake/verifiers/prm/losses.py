"""PRM training losses (paper Sec. 3.2): Bradley-Terry over ordered pairs, and cosine direction loss."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def preference_mask(dist: torch.Tensor) -> torch.Tensor:
    """[B, K] distances to the expert -> [B, K, K] bool, True where action i is closer than action j (i > j)."""
    return dist.unsqueeze(2) < dist.unsqueeze(1)


def bradley_terry_loss(rewards: torch.Tensor, dist: torch.Tensor) -> torch.Tensor:
    """Mean over all ordered pairs i > j (closer to the expert preferred) of -log sigma(r_i - r_j)."""
    mask = preference_mask(dist)
    margins = rewards.unsqueeze(2) - rewards.unsqueeze(1)
    losses = -F.logsigmoid(margins)
    return (losses * mask).sum() / mask.sum().clamp_min(1)


def direction_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean of 1 - <u_hat, u_gt> over every sampled action (both unit vectors, [..., 6])."""
    return (1.0 - (F.normalize(pred, dim=-1) * target).sum(-1)).mean()


def expert_loss(pred: torch.Tensor, expert_pose: torch.Tensor) -> torch.Tensor:
    """Mean squared error of the prefix's expert-pose estimate [B, 6] (the auxiliary `lambda_expert` term)."""
    return F.mse_loss(pred.float(), expert_pose.float())


def total_loss(rewards: torch.Tensor, directions: torch.Tensor, dist: torch.Tensor, u_gt: torch.Tensor,
               lambda_dir: float = 1.0, lambda_rew: float = 1.0,
               reward_rows: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """L_total = lambda_dir L_dir + lambda_rew L_rew; returns the three terms. `reward_rows` [B] bool: the tuples
    the Bradley-Terry term ranks (default all; the direction term always reads every tuple)."""
    if reward_rows is not None:
        rewards, dist = rewards[reward_rows], dist[reward_rows]
    l_rew = bradley_terry_loss(rewards, dist)
    l_dir = direction_loss(directions, u_gt)
    return {"loss": lambda_dir * l_dir + lambda_rew * l_rew, "loss_rew": l_rew, "loss_dir": l_dir}
