"""Cone tuples: one recorded proposal and a RoVer-DG cone grown from it, mixed into training in place of anchors."""

import math

import numpy as np
import pytest
import torch
from prm_helpers import train_on_biased_proposals

from rover_drake.tts.expansion import cone_sample
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.policy_tuples import cone_directions, mix_cone_tuples, sample_cone_tuples
from rover_drake.verifiers.prm.sampling import rmse_to_expert, sample_anchor_tuples


def _proposals(b=256, p=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    props = torch.rand(b, p, 7, generator=g) * 1.2 - 0.6
    props[..., 6] = torch.where(torch.rand(b, 1, generator=g) < 0.5, -0.7, 0.9)
    expert = torch.rand(b, 7, generator=g) * 1.2 - 0.6
    return props, expert


def _angle_deg(a, b):
    return torch.rad2deg(torch.acos((a * b).sum(-1).clamp(-1, 1)))


def test_cone_directions_are_unit_and_spread_over_the_cone_like_the_loops_sampler():
    u = torch.nn.functional.normalize(torch.randn(500, 6, generator=torch.Generator().manual_seed(0)), dim=-1)
    v = cone_directions(u, 8, math.radians(30), torch.Generator().manual_seed(1))
    assert v.shape == (500, 8, 6)
    assert torch.allclose(v.norm(dim=-1), torch.ones(500, 8), atol=1e-5)
    ang = _angle_deg(v, u.unsqueeze(1))
    assert float(ang.max()) <= 30.0 + 1e-3
    # the same law as the loop's numpy cone: angle U(0, alpha), so a mean of alpha / 2
    rng = np.random.default_rng(2)
    ref = [cone_sample(u[i].double().numpy(), 8, math.radians(30), 1.0, rng) for i in range(500)]
    ref = torch.tensor(np.stack(ref)).float()
    ref_ang = _angle_deg(torch.nn.functional.normalize(ref, dim=-1), u.unsqueeze(1))
    assert float(ang.mean()) == pytest.approx(15.0, abs=0.6)
    assert float(ang.mean()) == pytest.approx(float(ref_ang.mean()), abs=0.8)


def test_a_cone_tuple_is_one_proposal_and_short_steps_that_mostly_near_the_expert():
    props, expert = _proposals()
    cands = sample_cone_tuples(props, expert, 5, math.radians(30), 0.1, math.radians(60),
                               torch.Generator().manual_seed(3))
    assert cands.shape == (256, 5, 7)
    parent = cands[:, 0]
    gap = (parent[:, None, :6] - props[..., :6]).norm(dim=-1).min(dim=1).values
    assert float(gap.max()) < 1e-6  # the first candidate is a recorded proposal
    assert torch.equal(cands[..., 6], parent[:, None, 6].expand(256, 5))  # its gripper throughout
    steps = (cands[:, 1:, :6] - parent[:, None, :6]).norm(dim=-1)
    assert float(steps.mean()) == pytest.approx(0.1 * math.sqrt(2 / math.pi), rel=0.1)  # E|N(0, 0.1^2)|
    # the steps fan out from one axis, within alpha + axis_angle of the way to the expert
    way = torch.nn.functional.normalize(expert[:, :6] - parent[:, :6], dim=-1)
    ang = _angle_deg(torch.nn.functional.normalize(cands[:, 1:, :6] - parent[:, None, :6], dim=-1), way[:, None])
    assert float(ang.max()) <= 90.0 + 1e-3 and float(ang.mean()) < 45.0
    d = rmse_to_expert(expert, cands)
    assert float((d[:, 1:] < d[:, :1]).float().mean()) > 0.9
    # a wide axis draws cones that lead away, so the ranking has both sides to learn
    wide = sample_cone_tuples(props, expert, 5, math.radians(30), 0.1, math.pi, torch.Generator().manual_seed(3))
    dw = rmse_to_expert(expert, wide)
    assert 0.3 < float((dw[:, 1:] < dw[:, :1]).float().mean()) < 0.7
    again = sample_cone_tuples(props, expert, 5, math.radians(30), 0.1, math.radians(60),
                               torch.Generator().manual_seed(3))
    assert torch.equal(cands, again)
    with pytest.raises(ValueError, match="k must be >= 2"):
        sample_cone_tuples(props, expert, 1, 0.5, 0.1, 1.0)
    with pytest.raises(ValueError, match="finite"):
        sample_cone_tuples(torch.full_like(props, float("nan")), expert, 5, 0.5, 0.1, 1.0)
    with pytest.raises(ValueError, match=r"expert must have shape \[256, 7\]"):
        sample_cone_tuples(props, expert[:3], 5, 0.5, 0.1, 1.0)
    with pytest.raises(ValueError, match="sigma > 0"):
        sample_cone_tuples(props, expert, 5, 0.5, 0.0, 1.0)


def test_mixing_cone_tuples_touches_only_rows_with_proposals_and_draws_nothing_when_off():
    props, expert = _proposals(64)
    anchors = sample_anchor_tuples(expert, generator=torch.Generator().manual_seed(0)).actions
    props[::2] = float("nan")
    gen = torch.Generator().manual_seed(4)
    state = gen.get_state()
    assert mix_cone_tuples(anchors, props, expert, 0.0, 0.5, 0.1, 1.0, gen) is anchors
    assert mix_cone_tuples(anchors, None, expert, 1.0, 0.5, 0.1, 1.0, gen) is anchors
    assert torch.equal(gen.get_state(), state)
    mixed = mix_cone_tuples(anchors, props, expert, 1.0, 0.5, 0.1, 1.0, gen)
    assert torch.equal(mixed[::2], anchors[::2])
    first = (mixed[1::2, 0, None, :6] - props[1::2, :, :6]).norm(dim=-1).min(dim=-1).values
    assert float(first.max()) < 1e-6


def test_config_checks_name_the_cone_fields():
    assert PrmConfig(cone_tuple_fraction=0.5).cone_tuple_fraction == 0.5
    with pytest.raises(ValueError, match="cone_tuple_fraction must be in"):
        PrmConfig(cone_tuple_fraction=1.5)
    with pytest.raises(ValueError, match="use one of the two"):
        PrmConfig(cone_tuple_fraction=0.5, policy_tuple_fraction=0.5)
    with pytest.raises(ValueError, match="use one of the two"):
        PrmConfig(cone_tuple_fraction=0.5, sigma_far=0.5, far_losses="direction")
    with pytest.raises(ValueError, match="cone_axis_deg must be in"):
        PrmConfig(cone_axis_deg=200.0)
    with pytest.raises(ValueError, match="policy_expansion_sigma > 0"):
        PrmConfig(cone_tuple_fraction=0.5, policy_expansion_sigma=0.0)


def test_training_on_cone_tuples_learns_to_order_the_cone_at_the_policys_proposals():
    """Proposals share a bias of 0.3 per pose axis. On held-out ticks the PRM trained on cone tuples orders each
    cone (steps of about 0.08) by closeness to the expert better than the same run on anchors alone: measured
    0.93 of cone pairs right after 3 epochs, against 0.83."""
    cone, anchors = train_on_biased_proposals(cone_tuple_fraction=1.0), train_on_biased_proposals()
    assert cone["val_policy_cone_pairwise_acc"] >= 0.88, cone
    assert cone["val_policy_cone_pairwise_acc"] >= anchors["val_policy_cone_pairwise_acc"] + 0.05, (cone, anchors)
