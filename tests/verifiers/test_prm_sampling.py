"""Anchor-centered sampling, losses and metrics (pure torch)."""

import math

import pytest
import torch

from rover_drake.stats import spearman
from rover_drake.verifiers.prm.losses import bradley_terry_loss, direction_loss
from rover_drake.verifiers.prm.metrics import angle_error_deg, cosine_alignment, monotonicity, pairwise_accuracy
from rover_drake.verifiers.prm.sampling import (adaptive_sigma, anchor_scales, direction_targets, rmse_to_expert,
                                                sample_anchor_tuples, sample_distance_sweep)


@pytest.fixture(scope="module")
def tuples():
    g = torch.Generator().manual_seed(0)
    expert = torch.rand(4000, 7, generator=g) * 2 - 1
    return expert, sample_anchor_tuples(expert, sigma_base=0.1, k=0.5, sigma_min=0.02, num_better=3, num_worse=2,
                                        generator=g)


def test_halfspaces_and_gripper(tuples):
    expert, t = tuples
    assert t.actions.shape == (4000, 6, 7)
    anc = t.anchor[:, :6]
    better = ((t.better[..., :6] - anc[:, None]) * t.u_gt[:, None]).sum(-1)
    worse = ((t.worse[..., :6] - anc[:, None]) * t.u_gt[:, None]).sum(-1)
    assert (better > 0).all() and (worse < 0).all()
    # gripper inherited from the anchor, which inherits the expert's
    assert torch.equal(t.actions[..., 6], expert[:, 6:].expand(-1, 6))
    # u_gt is the unit vector from the anchor toward the expert
    assert torch.allclose(t.u_gt.norm(dim=-1), torch.ones(4000), atol=1e-6)
    to_expert = expert[:, :6] - anc
    assert torch.allclose(t.u_gt, to_expert / to_expert.norm(dim=-1, keepdim=True), atol=1e-6)
    # worse samples are always farther from the expert than the anchor
    dist = rmse_to_expert(expert, t.actions)
    assert (dist[:, 4:] > dist[:, :1]).all()


def test_anchor_noise_and_adaptive_sigma(tuples):
    expert, t = tuples
    noise = t.anchor[:, :6] - expert[:, :6]
    assert abs(float(noise.std()) - 0.1) < 0.005  # sigma_base
    assert torch.allclose(t.d0, noise.pow(2).mean(-1).sqrt(), atol=1e-6)
    assert torch.allclose(t.sigma_adapt, (0.5 * t.d0).clamp(0.02, 0.1))
    assert float(t.sigma_adapt.min()) >= 0.02 - 1e-6 and float(t.sigma_adapt.max()) <= 0.1 + 1e-6
    d0 = torch.tensor([0.0, 0.01, 0.1, 1.0])
    assert torch.allclose(adaptive_sigma(d0, k=2.0, sigma_min=0.03, sigma_base=0.1),
                          torch.tensor([0.03, 0.03, 0.1, 0.1]))
    # the spread of the better/worse samples follows sigma_adapt (per tuple)
    eps = t.actions[:, 1:, :6] - t.anchor[:, None, :6]
    ratio = eps.pow(2).mean(dim=(1, 2)).sqrt() / t.sigma_adapt
    assert abs(float(ratio.mean()) - 1.0) < 0.1


def test_direction_targets_and_sweep():
    expert = torch.tensor([[0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0]])
    acts = torch.tensor([[[0.1, 0.2, 0.3, 0.0, 0.0, 1.0, 1.0]]])
    assert torch.allclose(direction_targets(expert, acts), torch.tensor([[[0, 0, 0, 0, 0, -1.0]]]))
    sweep = sample_distance_sweep(expert, num=8, max_radius=0.4, generator=torch.Generator().manual_seed(1))
    radii = (sweep[0, :, :6] - expert[0, :6]).norm(dim=-1)
    assert torch.allclose(radii, torch.linspace(0.05, 0.4, 8), atol=1e-6)
    assert (sweep[..., 6] == 1.0).all()


def test_losses_and_metrics():
    dist = torch.tensor([[0.1, 0.3, 0.2]])
    good = -dist
    assert bradley_terry_loss(good, dist) < bradley_terry_loss(dist, dist)
    assert math.isclose(float(bradley_terry_loss(torch.zeros(1, 3), dist)), math.log(2), rel_tol=1e-6)
    assert pairwise_accuracy(good, dist) == 1.0 and pairwise_accuracy(dist, dist) == 0.0
    u = torch.nn.functional.normalize(torch.randn(5, 6), dim=-1)
    assert float(direction_loss(u, u)) < 1e-6 and abs(float(direction_loss(-u, u)) - 2.0) < 1e-6
    assert abs(cosine_alignment(u, u) - 1.0) < 1e-6 and angle_error_deg(-u, u) == pytest.approx(180.0, abs=0.1)
    assert float(spearman(torch.tensor([1.0, 2, 3, 4]), torch.tensor([1.0, 3, 2, 4]))) == pytest.approx(0.8)
    assert monotonicity(good, dist) == pytest.approx(1.0) and monotonicity(torch.zeros(1, 3), dist) == 0.0


def test_sampler_rejects_bad_experts():
    with pytest.raises(ValueError, match=r"\[B, 7\]"):
        sample_anchor_tuples(torch.zeros(3, 6))
    with pytest.raises(ValueError, match="NaN"):
        sample_anchor_tuples(torch.full((2, 7), float("nan")))


def test_far_anchors_mix_two_scales_and_keep_the_halfspaces():
    g = torch.Generator().manual_seed(1)
    expert = torch.rand(4000, 7, generator=g) * 2 - 1
    scales = anchor_scales(4000, 0.1, 0.5, 0.25, generator=g)
    assert scales.unique().tolist() == pytest.approx([0.1, 0.5])
    far = scales > 0.3
    assert 0.2 < far.float().mean() < 0.3
    t = sample_anchor_tuples(expert, scales, k=0.5, sigma_min=0.01, generator=g)
    d0 = t.d0
    # each anchor lies about its own scale from the expert (RMSE of N(0, s^2) noise is about s)
    assert d0[far].median() == pytest.approx(0.5, rel=0.15) and d0[~far].median() == pytest.approx(0.1, rel=0.15)
    assert (t.sigma_adapt[~far] <= 0.1 + 1e-6).all() and (t.sigma_adapt[far] > 0.1).any()
    anc = t.anchor[:, :6]
    better = ((t.better[..., :6] - anc[:, None]) * t.u_gt[:, None]).sum(-1)
    worse = ((t.worse[..., :6] - anc[:, None]) * t.u_gt[:, None]).sum(-1)
    assert (better > 0).all() and (worse < 0).all()
    # off: every tuple at sigma_base, and no random draw spent
    g1, g2 = torch.Generator().manual_seed(2), torch.Generator().manual_seed(2)
    assert torch.equal(anchor_scales(5, 0.1, 0.0, 0.5, generator=g1), torch.full((5,), 0.1))
    assert torch.equal(torch.rand(3, generator=g1), torch.rand(3, generator=g2))
    with pytest.raises(ValueError, match="one per expert action"):
        sample_anchor_tuples(expert, torch.full((3,), 0.1))


def test_reward_rows_limit_the_ranking_term_and_not_the_direction_term():
    from rover_drake.verifiers.prm.configuration_prm import PrmConfig
    from rover_drake.verifiers.prm.losses import total_loss

    g = torch.Generator().manual_seed(3)
    rewards, dist = torch.randn(6, 5, generator=g), torch.rand(6, 5, generator=g)
    dirs = torch.randn(6, 5, 6, generator=g)
    u = torch.nn.functional.normalize(torch.randn(6, 5, 6, generator=g), dim=-1)
    near = torch.tensor([True, False, True, True, False, True])
    full = total_loss(rewards, dirs, dist, u)
    part = total_loss(rewards, dirs, dist, u, reward_rows=near)
    assert float(part["loss_rew"]) == pytest.approx(float(bradley_terry_loss(rewards[near], dist[near])))
    assert float(part["loss_rew"]) != pytest.approx(float(full["loss_rew"]))
    assert float(part["loss_dir"]) == pytest.approx(float(full["loss_dir"]))
    # the excluded rows' rewards do not matter
    scrambled = rewards.clone()
    scrambled[~near] = 100.0 * torch.randn(2, 5, generator=g)
    assert float(total_loss(scrambled, dirs, dist, u, reward_rows=near)["loss"]) == pytest.approx(float(part["loss"]))
    with pytest.raises(ValueError, match="far_losses"):
        PrmConfig(far_losses="reward")
    with pytest.raises(ValueError, match="policy_tuple_fraction"):
        PrmConfig(sigma_far=0.5, far_losses="direction", policy_tuple_fraction=0.5)
    with pytest.raises(ValueError, match="sigma_far"):
        PrmConfig(sigma_far=0.05)
