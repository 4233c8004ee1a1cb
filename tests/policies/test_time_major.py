"""The U-Net's time-major inference kernels (rover_drake/policies/diffusion/time_major.py) against PyTorch's own
layers and the standard U-Net forward, on random weights. Pure torch; no Drake."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from rover_drake.policies.diffusion import DiffusionConfig
from rover_drake.policies.diffusion import time_major
from rover_drake.policies.diffusion.modeling_diffusion import ConditionalUnet1D

TOL = 1e-5


def _tm(x):  # [B, C, T] <-> [B, T, C]
    return x.transpose(1, 2)


@pytest.mark.parametrize("c_in,c_out,k,stride,pad,bias", [(3, 5, 5, 1, 2, True), (6, 6, 3, 2, 1, True),
                                                          (4, 7, 1, 1, 0, False), (5, 4, 3, 1, 0, True)])
def test_conv1d_matches_torch(c_in, c_out, k, stride, pad, bias):
    g = torch.Generator().manual_seed(0)
    conv = nn.Conv1d(c_in, c_out, k, stride, pad, bias=bias)
    x = torch.randn(3, c_in, 9, generator=g)
    with torch.no_grad():
        want = conv(x)
        got = time_major.conv1d(conv, _tm(x).contiguous())
    assert got.shape == (3, want.shape[2], c_out)
    torch.testing.assert_close(got, _tm(want), atol=TOL, rtol=TOL)


@pytest.mark.parametrize("k,stride,pad", [(4, 2, 1), (3, 2, 0), (3, 1, 1)])
def test_conv_transpose1d_matches_torch(k, stride, pad):
    g = torch.Generator().manual_seed(1)
    conv = nn.ConvTranspose1d(6, 4, k, stride, pad)
    x = torch.randn(2, 6, 5, generator=g)
    with torch.no_grad():
        want = conv(x)
        got = time_major.conv_transpose1d(conv, _tm(x).contiguous())
    torch.testing.assert_close(got, _tm(want), atol=TOL, rtol=TOL)


def test_group_norm_matches_torch():
    norm = nn.GroupNorm(4, 12)
    with torch.no_grad():
        norm.weight.normal_()
        norm.bias.normal_()
        x = torch.randn(3, 12, 7) * 3 + 1
        torch.testing.assert_close(time_major.group_norm(norm, _tm(x).contiguous()), _tm(norm(x)), atol=TOL, rtol=TOL)


def test_unsupported_layers_are_refused():
    with pytest.raises(ValueError, match="groups 1"):
        time_major.conv1d(nn.Conv1d(4, 4, 3, groups=2), torch.zeros(1, 5, 4))
    with pytest.raises(ValueError, match="output padding"):
        time_major.conv_transpose1d(nn.ConvTranspose1d(4, 4, 3, 2, output_padding=1), torch.zeros(1, 5, 4))


def _random_unet(seed=0):
    config = DiffusionConfig.preset("tiny", horizon=16, down_dims=(16, 32, 64))
    torch.manual_seed(seed)
    unet = ConditionalUnet1D(config).eval()
    with torch.no_grad():  # GroupNorm's affine starts at (1, 0): randomize it so that a dropped affine shows
        for m in unet.modules():
            if isinstance(m, nn.GroupNorm):
                m.weight.normal_(1.0, 0.3)
                m.bias.normal_(0.0, 0.3)
    return config, unet


def test_unet_time_major_forward_matches_forward():
    config, unet = _random_unet()
    g = torch.Generator().manual_seed(2)
    x = torch.randn(5, config.horizon, 7, generator=g)
    t = torch.tensor([3, 50, 99, 0, 17])
    cond = torch.randn(5, config.global_cond_dim, generator=g)
    with torch.no_grad():
        want = unet(x, t, cond)
        torch.testing.assert_close(unet.forward_time_major(x, t, cond), want, atol=TOL, rtol=TOL)
        # one observation and one step for every row: the FiLM terms are computed once and broadcast
        shared = unet(x, t[:1].expand(5), cond[:1].expand(5, -1))
        torch.testing.assert_close(unet.forward_time_major(x, t[:1], cond[:1]), shared, atol=TOL, rtol=TOL)


def test_sampling_computes_the_film_terms_of_all_steps_at_once():
    """`sample` in time-major form takes every DDIM step's FiLM terms from one pass (`film_terms` over rows
    (step, observation)); the actions equal the standard form's, for one shared observation and for one per row."""
    from rover_drake.policies.diffusion import DiffusionModel

    config = DiffusionConfig.preset("tiny", horizon=16, down_dims=(16, 32, 64))
    torch.manual_seed(0)
    model = DiffusionModel(config, device="cpu").eval()
    _, model.unet = _random_unet()
    g = torch.Generator().manual_seed(3)
    noise = torch.randn(4, config.horizon, 7, generator=g)
    for cond in (torch.randn(1, config.global_cond_dim, generator=g),
                 torch.randn(4, config.global_cond_dim, generator=g)):
        torch.testing.assert_close(model.sample(cond, noise, time_major=True), model.sample(cond, noise),
                                   atol=TOL, rtol=TOL)
    # rows of film_terms are independent: a block's terms for (t_i, c_i) are those of the single row
    t, cond = torch.tensor([7, 90, 0]), torch.randn(3, config.global_cond_dim, generator=g)
    with torch.no_grad():
        rows = model.unet.film_terms(t, cond)
        one = model.unet.film_terms(t[1:2], cond[1:2])
    assert len(rows) == len(model.unet.res_blocks()) == 12
    for (scale, bias), (s1, b1) in zip(rows, one):
        assert scale.shape[:2] == (3, 1)
        torch.testing.assert_close(scale[1:2], s1, atol=TOL, rtol=TOL)
        torch.testing.assert_close(bias[1:2], b1, atol=TOL, rtol=TOL)


def test_packed_weights_follow_in_place_updates_and_replacement():
    config, unet = _random_unet()
    x = torch.randn(2, config.horizon, 7)
    t, cond = torch.tensor([5, 5]), torch.randn(2, config.global_cond_dim)
    with torch.no_grad():
        unet.forward_time_major(x, t, cond)  # fills the caches
        for p in unet.parameters():
            p.mul_(0.9)  # what an optimizer or EMA step does
        torch.testing.assert_close(unet.forward_time_major(x, t, cond), unet(x, t, cond), atol=TOL, rtol=TOL)
        _, other = _random_unet(seed=1)
        unet.load_state_dict(other.state_dict())
        torch.testing.assert_close(unet.forward_time_major(x, t, cond), other(x, t, cond), atol=TOL, rtol=TOL)


def test_gradients_reach_every_weight_through_the_time_major_forward():
    config, unet = _random_unet()
    x = torch.randn(3, config.horizon, 7)
    t, cond = torch.tensor([1, 2, 3]), torch.randn(3, config.global_cond_dim)
    with torch.no_grad():
        unet.forward_time_major(x, t, cond)  # a cached (no-grad) packing must not leak into a recorded pass
    unet(x, t, cond).square().mean().backward()
    want = {n: p.grad.clone() for n, p in unet.named_parameters()}
    unet.zero_grad()
    unet.forward_time_major(x, t, cond).square().mean().backward()
    for n, p in unet.named_parameters():
        assert p.grad is not None, n
        torch.testing.assert_close(p.grad, want[n], atol=1e-5, rtol=1e-4, msg=n)


def test_bench_dp_times_both_forms_and_finds_them_equal(tmp_path):
    from rover_drake.bench.dp import bench_dp
    from rover_drake.policies.diffusion import DiffusionModel

    torch.manual_seed(0)
    DiffusionModel(DiffusionConfig.preset("tiny"), device="cpu").save_pretrained(tmp_path / "dp")
    report = bench_dp(str(tmp_path / "dp"), repeats=2, threads=1, sizes=(3,))
    row = report["calls"]["N=3"]
    assert set(row["call_ms_median"]) == {"time_major", "standard"} and min(row["call_ms_median"].values()) > 0
    assert report["forms_time_major"] == {"time_major": True, "standard": False}  # whatever the policy's default
    assert row["standard_over_time_major"] > 0
    assert 0 <= row["max_abs_action_difference"] < 1e-4
    assert report["setting"]["cpu_capability"] and report["setting"]["torch_threads"] == 1
    with pytest.raises(ValueError, match="repeats"):
        bench_dp(str(tmp_path / "dp"), repeats=0)


def test_the_policy_runs_time_major_unless_asked_and_every_entry_point_can_choose(tmp_path):
    from rover_drake.eval.runner import EvalConfig, loop_settings
    from rover_drake.policies.diffusion import DiffusionPolicy
    from rover_drake.rollout.settings import LoopSettings, make_policy

    torch.manual_seed(0)
    policy = DiffusionPolicy(DiffusionConfig.preset("tiny"), device="cpu")
    layers = policy.with_time_major(False)
    assert policy.time_major and not layers.time_major and not layers.with_action_steps(2).time_major
    rng = np.random.default_rng(0)
    obs = {"overhead": rng.integers(0, 256, (2, 32, 32, 3), dtype=np.uint8),
           "wrist": rng.integers(0, 256, (2, 32, 32, 3), dtype=np.uint8),
           "state": np.zeros((2, 8), np.float32), "instruction": "push the red button"}
    a = policy.predict_action(obs, 4, np.random.default_rng(1))
    b = layers.predict_action(obs, 4, np.random.default_rng(1))
    np.testing.assert_allclose(a, b, atol=1e-4)
    with pytest.raises(ValueError, match="time_major"):
        DiffusionPolicy(policy.model, time_major="yes")
    # LoopSettings (and through it eval and bench loop) picks the form; the policy note says which ran
    policy.model.save_pretrained(tmp_path / "dp")
    for flag, note in ((True, "time-major U-Net"), (False, "PyTorch's conv layers")):
        made, what = make_policy(LoopSettings(policy="dp", policy_checkpoint=str(tmp_path / "dp"),
                                              dp_time_major=flag), None)
        assert made.time_major is flag and note in what
    cfg = EvalConfig(tasks=("push_button/seen",), methods=("base",), policy="dp", dp_time_major=False, episodes=1)
    assert loop_settings(cfg, "base", "push_button", "seen", 1, 0, 0.1).dp_time_major is False
    assert EvalConfig(tasks=("push_button/seen",), methods=("base",), policy="dp", episodes=1).dp_time_major
    # the scripted policy has no U-Net: recorded False, as folders from before the setting imply
    assert EvalConfig(tasks=("push_button/seen",), methods=("base",), policy="scripted", episodes=1).dp_time_major \
        is False
