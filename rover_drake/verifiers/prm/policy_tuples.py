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

The proposals come from ticks of expert demonstrations (`rover-drake prm-proposals`); the expert action recorded
at the same tick is the label.
"""

from __future__ import annotations

import torch

from rover_drake.interfaces import POSE_DIM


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
    if proposals is None or fraction <= 0:
        return actions
    if proposals.shape[0] != actions.shape[0]:
        raise ValueError(f"proposals have {proposals.shape[0]} rows for {actions.shape[0]} tuples")
    has = torch.isfinite(proposals).flatten(1).all(dim=1)
    use = has & (torch.rand(actions.shape[0], generator=generator, device=actions.device) < fraction)
    if not bool(use.any()):
        return actions
    out = actions.clone()
    out[use] = sample_policy_tuples(proposals[use], actions.shape[1], expansion_sigma, generator).to(actions.dtype)
    return out
