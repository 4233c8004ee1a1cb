"""Anchor-centered, direction-guided sampling of training tuples (paper Sec. 3.2). Pure torch, no Drake.

Given expert actions a_e = [pose(6), g]:
  anchor      a_anc^pose = a_e^pose + n,  n ~ N(0, sigma_base^2 I6),  g_anc = g_e
  direction   u_gt = (a_e^pose - a_anc^pose) / ||.||,  d0 = RMSE(a_anc^pose, a_e^pose)
  spread      sigma_adapt = clip(k d0, sigma_min, sigma_base)
  better      a_anc^pose + eps_b, eps_b ~ N(0, sigma_adapt^2 I6) flipped into H+ (eps_b . u_gt > 0)
  worse       a_anc^pose + eps_w, flipped into H- (eps_w . u_gt < 0); gripper inherited from the anchor.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from rover_drake.interfaces import POSE_DIM


@dataclass
class AnchorTuples:
    """A batch of anchor-centered tuples. `actions` [B, K, 7] = [anchor, better x nb, worse x nw]."""

    actions: torch.Tensor
    u_gt: torch.Tensor  # [B, 6] unit vector from the anchor toward the expert
    d0: torch.Tensor  # [B] RMSE between anchor and expert (pose subspace)
    sigma_adapt: torch.Tensor  # [B]
    num_better: int
    num_worse: int

    @property
    def anchor(self) -> torch.Tensor:
        return self.actions[:, 0]

    @property
    def better(self) -> torch.Tensor:
        return self.actions[:, 1:1 + self.num_better]

    @property
    def worse(self) -> torch.Tensor:
        return self.actions[:, 1 + self.num_better:]


def adaptive_sigma(d0: torch.Tensor, k: float, sigma_min: float, sigma_base: float | torch.Tensor) -> torch.Tensor:
    """sigma_adapt = clip(k * d0, sigma_min, sigma_base); sigma_base a number or one per row of d0."""
    top = torch.as_tensor(sigma_base, dtype=d0.dtype, device=d0.device).expand_as(d0)
    return torch.minimum(torch.clamp(k * d0, min=sigma_min), top)


def flip_into_halfspace(eps: torch.Tensor, u: torch.Tensor, positive: bool) -> torch.Tensor:
    """Negate samples on the wrong side: eps [B, n, 6], u [B, 6]. Better: eps.u > 0; worse: eps.u < 0."""
    dot = (eps * u.unsqueeze(1)).sum(-1, keepdim=True)
    wrong = dot <= 0 if positive else dot >= 0
    return torch.where(wrong, -eps, eps)


def sample_anchor_tuples(expert: torch.Tensor, sigma_base: float | torch.Tensor = 0.1, k: float = 1.0,
                         sigma_min: float = 0.01, num_better: int = 2, num_worse: int = 2,
                         generator: torch.Generator | None = None) -> AnchorTuples:
    """Sample one anchor-centered tuple per expert action. expert: [B, 7] -> `AnchorTuples` with K = 1+nb+nw.

    sigma_base: the anchor noise scale, one number or one per tuple ([B]; `anchor_scales`)."""
    if expert.ndim != 2 or expert.shape[1] != POSE_DIM + 1:
        raise ValueError(f"expert actions must have shape [B, 7], got {tuple(expert.shape)}")
    if not torch.isfinite(expert).all():
        raise ValueError("expert actions contain NaN or inf")
    b = expert.shape[0]
    dev, dt = expert.device, expert.dtype

    def normal(*shape: int) -> torch.Tensor:
        return torch.randn(*shape, generator=generator, device=dev, dtype=dt)

    e_pose, grip = expert[:, :POSE_DIM], expert[:, POSE_DIM:]
    scale = torch.as_tensor(sigma_base, dtype=dt, device=dev)
    if scale.ndim not in (0, 1) or (scale.ndim == 1 and scale.shape[0] != b):
        raise ValueError(f"sigma_base must be a number or one per expert action ([{b}]), got shape {tuple(scale.shape)}")
    anc_pose = e_pose + scale.reshape(-1, 1) * normal(b, POSE_DIM)
    diff = e_pose - anc_pose
    dist = diff.norm(dim=-1)
    u_gt = diff / dist.clamp_min(1e-12).unsqueeze(-1)
    d0 = dist / POSE_DIM ** 0.5  # RMSE = sqrt(mean(diff^2))
    sigma = adaptive_sigma(d0, k, sigma_min, scale)
    eps_b = flip_into_halfspace(sigma.view(b, 1, 1) * normal(b, num_better, POSE_DIM), u_gt, positive=True)
    eps_w = flip_into_halfspace(sigma.view(b, 1, 1) * normal(b, num_worse, POSE_DIM), u_gt, positive=False)
    poses = torch.cat([anc_pose.unsqueeze(1), anc_pose.unsqueeze(1) + eps_b, anc_pose.unsqueeze(1) + eps_w], dim=1)
    actions = torch.cat([poses, grip.unsqueeze(1).expand(b, poses.shape[1], 1)], dim=-1)
    return AnchorTuples(actions, u_gt, d0, sigma, num_better, num_worse)


def anchor_scales(b: int, sigma_base: float, sigma_far: float, far_fraction: float,
                  generator: torch.Generator | None = None, device=None, dtype=torch.float32) -> torch.Tensor:
    """[B] anchor noise scales: sigma_far for a random `far_fraction` of the tuples, sigma_base for the rest.

    Ours. Anchors within sigma_base of the expert teach fine ranking there; a base policy's proposals can sit
    several times farther away, where the direction toward the expert (in z, say) is only learned from anchors
    drawn that far. sigma_far = 0 gives the paper's single scale."""
    base = torch.full((b,), float(sigma_base), device=device, dtype=dtype)
    if sigma_far <= 0 or far_fraction <= 0:
        return base
    far = torch.rand(b, generator=generator, device=device) < far_fraction
    return torch.where(far, torch.full_like(base, float(sigma_far)), base)


def rmse_to_expert(expert: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """RMSE in the pose subspace between each action [B, K, 7] and its expert [B, 7] -> [B, K]."""
    diff = actions[..., :POSE_DIM] - expert[:, None, :POSE_DIM]
    return diff.pow(2).mean(-1).sqrt()


def direction_targets(expert: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """u_gt(a_e, a_x) = (a_e^pose - a_x^pose) / ||.|| for each action [B, K, 7] -> [B, K, 6]."""
    diff = expert[:, None, :POSE_DIM] - actions[..., :POSE_DIM]
    return diff / diff.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def sample_distance_sweep(expert: torch.Tensor, num: int = 16, max_radius: float = 0.5,
                          generator: torch.Generator | None = None) -> torch.Tensor:
    """Validation probe for monotonicity: `num` actions per expert at L2 radii spread over (0, max_radius] in
    random pose directions, gripper kept. expert [B, 7] -> [B, num, 7]."""
    b = expert.shape[0]
    dirs = torch.randn(b, num, POSE_DIM, generator=generator, device=expert.device, dtype=expert.dtype)
    dirs = dirs / dirs.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    radii = torch.linspace(max_radius / num, max_radius, num, device=expert.device, dtype=expert.dtype)
    poses = expert[:, None, :POSE_DIM] + radii.view(1, num, 1) * dirs
    return torch.cat([poses, expert[:, None, POSE_DIM:].expand(b, num, 1)], dim=-1)
