"""Policy-proposal tuples: PRM training candidates drawn from a base policy's own proposals. Pure torch, no Drake.

This is our addition to the paper's training (Sec. 3.2), whose anchor tuples (`sampling.py`) sit within a few
sigma_base of the expert with zero-mean errors. RoVer ranks something else: a learned policy's N proposals, whose
errors are shared by the draws of one tick. Around zero-mean noise the proposals' mean is the best estimate there
is, so a PRM trained on anchors alone ranks a policy's proposals no better than `consensus` (the candidate nearest
their mean). These tuples show the PRM the policy's own mistakes:

  candidates  K of the P proposals recorded at a training tick (without replacement while K <= P), each moved by a
              Gaussian expansion N(0, sigma^2 I6) with probability 1/2 (RoVer's random expansion), pose clipped to
              [-1, 1] as the loop clips it; all carry the tick's voted gripper (recorded with the proposals)
  labels      as for anchors: distance to the expert action and the unit direction toward it

Cone tuples (`sample_cone_tuples`) take one proposal and grow RoVer-DG's cone from it, so the reward learns to
order what the cone offers.

The proposals come from ticks of expert demonstrations (`rover-drake prm-proposals`); the expert action recorded
at the same tick is the label.
"""

from __future__ import annotations

import torch

from rover_drake.interfaces import POSE_DIM

from .sampling import direction_targets


def sample_policy_tuples(proposals: torch.Tensor, k: int, expansion_sigma: float,
                         generator: torch.Generator | None = None) -> torch.Tensor:
    """proposals [B, P, 7] (finite, voted gripper) -> candidates [B, k, 7]."""
    if proposals.ndim != 3 or proposals.shape[2] != POSE_DIM + 1 or proposals.shape[1] < 1:
        raise ValueError(f"proposals must have shape [B, P >= 1, 7], got {tuple(proposals.shape)}")
    if not torch.isfinite(proposals).all():
        raise ValueError("policy proposals contain NaN or inf")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if not expansion_sigma >= 0:
        raise ValueError(f"expansion_sigma must be >= 0, got {expansion_sigma}")
    b, p, _ = proposals.shape
    dev, dt = proposals.device, proposals.dtype
    if k <= p:
        pick = torch.rand(b, p, generator=generator, device=dev).argsort(dim=1)[:, :k]  # k distinct per row
    else:
        pick = torch.randint(0, p, (b, k), generator=generator, device=dev)
    cands = torch.gather(proposals, 1, pick.unsqueeze(-1).expand(b, k, proposals.shape[2])).clone()
    moved = torch.rand(b, k, 1, generator=generator, device=dev) < 0.5
    noise = expansion_sigma * torch.randn(b, k, POSE_DIM, generator=generator, device=dev, dtype=dt)
    cands[..., :POSE_DIM] = (cands[..., :POSE_DIM] + moved * noise).clamp(-1.0, 1.0)
    return cands


def mix_policy_tuples(actions: torch.Tensor, proposals: torch.Tensor | None, fraction: float,
                      expansion_sigma: float, generator: torch.Generator | None = None) -> torch.Tensor:
    """Replace the tuples of a random `fraction` of the rows that have proposals by policy-proposal tuples.

    actions [B, K, 7] (anchor tuples); proposals [B, P, 7], NaN rows where a tick has none (or None) -> [B, K, 7].
    With fraction 0 or no proposals, `actions` is returned as it is and no random number is drawn."""
    return _mix(actions, proposals, fraction, generator, lambda use: sample_policy_tuples(
        proposals[use], actions.shape[1], expansion_sigma, generator))


def _mix(actions: torch.Tensor, proposals: torch.Tensor | None, fraction: float,
         generator: torch.Generator | None, sample) -> torch.Tensor:
    """Rows with proposals, each chosen with probability `fraction`, get `sample(use)` [n_use, K, 7]."""
    if proposals is None or fraction <= 0:
        return actions
    if proposals.shape[0] != actions.shape[0]:
        raise ValueError(f"proposals have {proposals.shape[0]} rows for {actions.shape[0]} tuples")
    has = torch.isfinite(proposals).flatten(1).all(dim=1)
    use = has & (torch.rand(actions.shape[0], generator=generator, device=actions.device) < fraction)
    if not bool(use.any()):
        return actions
    out = actions.clone()
    out[use] = sample(use).to(actions.dtype)
    return out


def cone_directions(u: torch.Tensor, k: int, alpha: float, generator: torch.Generator | None = None) -> torch.Tensor:
    """k unit vectors per row at an angle U(0, alpha) from the unit direction u [B, 6] -> [B, k, 6]: the angular
    part of Algorithm 1's cone (`tts.expansion.cone_sample` draws the same law one direction at a time)."""
    b, dev, dt = u.shape[0], u.device, u.dtype
    v = torch.randn(b, k, POSE_DIM, generator=generator, device=dev, dtype=dt)
    p = v - (v * u.unsqueeze(1)).sum(-1, keepdim=True) * u.unsqueeze(1)
    p = p / p.norm(dim=-1, keepdim=True).clamp_min(1e-12)  # v parallel to u has probability zero
    theta = alpha * torch.rand(b, k, 1, generator=generator, device=dev, dtype=dt)
    return theta.cos() * u.unsqueeze(1) + theta.sin() * p


def sample_cone_tuples(proposals: torch.Tensor, expert: torch.Tensor, k: int, alpha: float, sigma: float,
                       axis_angle: float, generator: torch.Generator | None = None) -> torch.Tensor:
    """Cone tuples (ours): what RoVer-DG's reward ranks, one proposal and the cone grown from it.

    Per row, one of the P recorded proposals, then k - 1 cone expansions of it: steps |N(0, sigma^2)| within
    `alpha` of an axis drawn within `axis_angle` of the true way to the expert (a learned direction is that far
    off), pose clipped to [-1, 1]. Ranking them by distance to the expert teaches the reward its slope along a
    cone a few hundredths long, at the policy's own proposals rather than around the expert.
    proposals [B, P, 7] (finite), expert [B, 7] -> candidates [B, k, 7]; angles in radians."""
    if proposals.ndim != 3 or proposals.shape[2] != POSE_DIM + 1 or proposals.shape[1] < 1:
        raise ValueError(f"proposals must have shape [B, P >= 1, 7], got {tuple(proposals.shape)}")
    if expert.shape != (proposals.shape[0], POSE_DIM + 1):
        raise ValueError(f"expert must have shape [{proposals.shape[0]}, 7], got {tuple(expert.shape)}")
    if not (torch.isfinite(proposals).all() and torch.isfinite(expert).all()):
        raise ValueError("cone tuples need finite proposals and expert actions")
    if k < 2:
        raise ValueError(f"k must be >= 2 (the proposal and at least one expansion), got {k}")
    if not (sigma > 0 and 0 <= alpha <= torch.pi and 0 <= axis_angle <= torch.pi):
        raise ValueError(f"need sigma > 0 and angles in [0, pi], got sigma={sigma}, alpha={alpha}, "
                         f"axis_angle={axis_angle}")
    b, p, _ = proposals.shape
    dev, dt = proposals.device, proposals.dtype
    pick = torch.randint(0, p, (b,), generator=generator, device=dev)
    parent = proposals[torch.arange(b, device=dev), pick]  # [B, 7]
    way = direction_targets(expert, parent.unsqueeze(1))[:, 0]
    axis = cone_directions(way, 1, axis_angle, generator)[:, 0]
    steps = sigma * torch.randn(b, k - 1, 1, generator=generator, device=dev, dtype=dt).abs()
    cands = parent.unsqueeze(1).repeat(1, k, 1)
    cands[:, 1:, :POSE_DIM] = (cands[:, 1:, :POSE_DIM] + steps * cone_directions(axis, k - 1, alpha, generator)
                               ).clamp(-1.0, 1.0)
    return cands


def mix_cone_tuples(actions: torch.Tensor, proposals: torch.Tensor | None, expert: torch.Tensor, fraction: float,
                    alpha: float, sigma: float, axis_angle: float,
                    generator: torch.Generator | None = None) -> torch.Tensor:
    """As `mix_policy_tuples`, with cone tuples (`sample_cone_tuples`) in place of the chosen rows' tuples."""
    return _mix(actions, proposals, fraction, generator, lambda use: sample_cone_tuples(
        proposals[use], expert[use], actions.shape[1], alpha, sigma, axis_angle, generator))
