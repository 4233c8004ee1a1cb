"""The PRM's exact perception cache, batch invariance, unit directions, and input validation."""

import numpy as np
import pytest
import torch

from rover_drake.bench.baselines import score_feature_cache, score_no_cache
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm

from prm_helpers import make_obs


def _actions(k: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (k, 7)).astype(np.float32)


def test_token_layout(tiny_config):
    # [text, state, 2 x (global + 9 latents)] then action, reward query, direction query
    assert tiny_config.prefix_len == 2 + 2 * (1 + 9)
    assert tiny_config.seq_len == tiny_config.prefix_len + 3


def test_cached_scores_equal_uncached(tiny_model, tiny_config):
    obs = make_obs(tiny_config)
    acts = _actions(37)
    cache = tiny_model.pre_encode(obs)
    r, d = tiny_model.score(cache, acts, chunk_size=8)  # several chunks, one partial
    r_full, d_full = score_no_cache(tiny_model, obs, acts)
    assert r.std() > 0.05, "rewards must vary across candidates for this test to mean anything"
    assert (r - r_full).abs().max() < 1e-5
    assert (d - d_full).abs().max() < 1e-5
    # the feature-level cache (encoders only) agrees too
    r_feat, d_feat = score_feature_cache(tiny_model, cache, acts)
    assert (r_feat - r_full).abs().max() < 1e-5
    assert (d_feat - d_full).abs().max() < 1e-5
    # and so does the batched training forward, with and without a shared prefix
    batch = {k: np.stack([obs[k], obs[k]]) for k in ("overhead", "wrist", "state")}
    batch["instruction"] = [obs["instruction"]] * 2
    with torch.no_grad():
        for share in (False, True):
            rb, db = tiny_model(batch, np.stack([acts, acts]), share_prefix=share)
            assert (rb[1] - r_full).abs().max() < 1e-5
            assert (db[0] - d_full).abs().max() < 1e-5


def test_cache_depends_on_the_observation(tiny_model, tiny_config):
    acts = _actions(8)
    r1, _ = tiny_model.score(tiny_model.pre_encode(make_obs(tiny_config, seed=0)), acts)
    obs2 = make_obs(tiny_config, seed=0, instruction="push the blue button")
    r2, _ = tiny_model.score(tiny_model.pre_encode(obs2), acts)
    assert (r1 - r2).abs().max() > 1e-4  # the instruction reaches the score


def test_batch_invariance_and_unit_directions(tiny_model, tiny_config):
    cache = tiny_model.pre_encode(make_obs(tiny_config, seed=3))
    acts = _actions(20, seed=4)
    r_all, d_all = tiny_model.score(cache, acts)
    singles = [tiny_model.score(cache, acts[i:i + 1]) for i in range(len(acts))]
    r_one = torch.cat([s[0] for s in singles])
    d_one = torch.cat([s[1] for s in singles])
    assert torch.allclose(r_all, r_one, atol=1e-5)
    assert torch.allclose(d_all, d_one, atol=1e-5)
    assert r_all.shape == (20,) and d_all.shape == (20, 6)
    assert torch.allclose(d_all.norm(dim=-1), torch.ones(20), atol=1e-5)


def test_bf16_scoring_ranks_like_fp32(tiny_model, tiny_config):
    cache = tiny_model.pre_encode(make_obs(tiny_config, seed=5))
    acts = _actions(64, seed=6)
    r32, _ = tiny_model.score(cache, acts)
    r16, d16 = tiny_model.score(cache, acts, dtype=torch.bfloat16)
    assert r16.dtype == torch.float32 and torch.isfinite(r16).all()
    assert torch.allclose(d16.norm(dim=-1), torch.ones(64), atol=1e-4)
    assert torch.corrcoef(torch.stack([r32, r16]))[0, 1] > 0.99


def test_stale_cache_is_refused(tiny_config):
    model = RoVerPrm(tiny_config, device="cpu").eval()
    cache = model.pre_encode(make_obs(tiny_config))
    with torch.no_grad():
        model.reward_query.add_(1.0)
    with pytest.raises(ValueError, match="pre_encode again"):
        model.score(cache, _actions(2))


@pytest.mark.parametrize("bad, match", [
    (np.zeros((5, 6), np.float32), r"\[K, 7\]"),
    (np.zeros((7,), np.float32), r"\[K, 7\]"),
    (np.zeros((0, 7), np.float32), "at least one"),
    (np.array([[0, 0, 0, 0, 0, np.nan, 1]], np.float32), "NaN or inf"),
    (np.array([[0, 0, np.inf, 0, 0, 0, 1]], np.float32), "NaN or inf"),
    ("left", "numpy array or torch tensor"),
])
def test_bad_actions_raise(tiny_model, tiny_config, bad, match):
    cache = tiny_model.pre_encode(make_obs(tiny_config))
    with pytest.raises(ValueError, match=match):
        tiny_model.score(cache, bad)


def test_bad_observations_raise(tiny_model, tiny_config):
    s = tiny_config.image_size
    obs = make_obs(tiny_config)
    with pytest.raises(ValueError, match=rf"overhead image must be uint8 \[{s}, {s}, 3\].*got shape \(64, 64, 3\)"):
        tiny_model.pre_encode({**obs, "overhead": np.zeros((64, 64, 3), np.uint8)})
    with pytest.raises(ValueError, match="wrist image must be uint8.*dtype"):
        tiny_model.pre_encode({**obs, "wrist": np.zeros((s, s, 3), np.float32)})
    with pytest.raises(ValueError, match=r"state must have shape \[8\]"):
        tiny_model.pre_encode({**obs, "state": np.zeros(6, np.float32)})
    with pytest.raises(ValueError, match="NaN or inf"):
        tiny_model.pre_encode({**obs, "state": np.full(8, np.nan, np.float32)})
    with pytest.raises(ValueError, match="missing"):
        tiny_model.pre_encode({"overhead": obs["overhead"]})
    with pytest.raises(ValueError, match="instruction must be a str"):
        tiny_model.pre_encode({**obs, "instruction": 3})
    with pytest.raises(ValueError, match="PerceptionCache"):
        tiny_model.score(obs, _actions(2))
    batch = {k: np.stack([obs[k]] * 2) for k in ("overhead", "wrist", "state")}
    batch["instruction"] = [obs["instruction"]] * 2
    with pytest.raises(ValueError, match=r"\[B, K, 7\] with B=2"):
        tiny_model(batch, np.zeros((3, 4, 7), np.float32))


def test_config_validation():
    with pytest.raises(ValueError, match="unknown PRM preset 'huge'"):
        PrmConfig.preset("huge")
    with pytest.raises(ValueError, match="divisible"):
        PrmConfig.preset("tiny", hidden_size=66)
    with pytest.raises(ValueError, match="sigma_min"):
        PrmConfig.preset("tiny", sigma_min=0.5)
    with pytest.raises(ValueError, match="unknown fields"):
        PrmConfig.from_dict({"hidden_sise": 3})


def test_paper_preset_sizes():
    cfg = PrmConfig.preset("paper")
    assert (cfg.hidden_size, cfg.num_layers, cfg.num_heads, cfg.ffn_mult * cfg.hidden_size) == (384, 12, 12, 1536)
    assert (cfg.vision_width, cfg.vision_layers, cfg.patch_size) == (768, 12, 16)
    assert (cfg.text_width, cfg.text_layers, cfg.text_embed_dim) == (512, 12, 512)
    assert (cfg.resampler_latents, cfg.resampler_depth, cfg.resampler_dim_head, cfg.resampler_heads) == (9, 3, 128, 4)
    assert cfg.freeze_vision and cfg.freeze_text and cfg.dropout == 0.1


def test_amplifier_and_heads_have_the_papers_shapes(tiny_model, tiny_config):
    """Action Amplifier H -> 2H -> H (GELU, LayerNorm); reward head H -> H/2 -> H/4 -> 1; direction head
    H -> H/2 -> 6, normalized."""
    h = tiny_config.hidden_size
    lin = [m for m in tiny_model.amplifier if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in lin] == [(h, 2 * h), (2 * h, h)]
    assert isinstance(tiny_model.amplifier[-1], torch.nn.LayerNorm)
    assert any(isinstance(m, torch.nn.GELU) for m in tiny_model.amplifier)
    lin = [m for m in tiny_model.reward_head if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in lin] == [(h, h // 2), (h // 2, h // 4), (h // 4, 1)]
    lin = [m for m in tiny_model.direction_head if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in lin] == [(h, h // 2), (h // 2, 6)]
    x = torch.randn(5, h)
    r, d = tiny_model._heads(x, x)
    assert r.shape == (5,) and d.shape == (5, 6)
    assert torch.allclose(d.norm(dim=-1), torch.ones(5), atol=1e-5)


def test_cached_fp32_path_single_layer_matches_uncached(tiny_config):
    """A one-layer model: layer 0 is also the last (prescaled layer-0 queries, action row dropped)."""
    import dataclasses

    from prm_helpers import sharpen

    torch.manual_seed(1)
    model = sharpen(RoVerPrm(dataclasses.replace(tiny_config, num_layers=1), device="cpu", dtype="fp32")).eval()
    obs = make_obs(tiny_config, seed=3)
    acts = _actions(7)
    r, d = model.score(model.pre_encode(obs), acts, chunk_size=3)
    r_full, d_full = score_no_cache(model, obs, acts)
    assert r.std() > 0.01
    assert (r - r_full).abs().max() < 1e-5
    assert (d - d_full).abs().max() < 1e-5


def test_estimate_reward_form_scores_by_distance_to_the_expert_estimate(tiny_config):
    """reward_form "estimate": the cached score equals the full forward, and its reward is the head's reward minus
    the squared distance to the cached expert estimate on the learned scale."""
    import dataclasses
    import math

    from prm_helpers import sharpen

    torch.manual_seed(0)
    cfg = dataclasses.replace(tiny_config, reward_form="estimate")
    model = sharpen(RoVerPrm(cfg, device="cpu", dtype="fp32")).eval()
    obs = make_obs(cfg, seed=2)
    cache = model.pre_encode(obs)
    assert cache.expert is not None and cache.expert.shape == (6,)
    acts = torch.from_numpy(np.random.default_rng(1).uniform(-1, 1, (10, 7)).astype(np.float32))
    r, d = model.score(cache, acts)
    batch = {k: (v[None] if k != "instruction" else [v]) for k, v in obs.items() if k != "time"}
    rf, df, est = model(batch, acts[None], return_expert=True)
    # rewards here are in the hundreds (a sharp distance term), so fp32 agreement is relative: a few ulps
    torch.testing.assert_close(r, rf[0], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(cache.expert, est[0], atol=1e-5, rtol=0)
    torch.testing.assert_close(d, df[0], atol=1e-5, rtol=0)  # the cached directions are the full forward's
    assert d.shape == (10, 6) and torch.allclose(d.norm(dim=-1), torch.ones(10), atol=1e-5)
    # the same model without the distance term (the weights shared): the difference is exactly that term
    head_only = RoVerPrm(dataclasses.replace(cfg, reward_form="head", lambda_expert=1.0), device="cpu", dtype="fp32")
    head_only.load_state_dict({k: v for k, v in model.state_dict().items() if k != "estimate_log_tau"})
    r_head, _ = head_only.eval().score(head_only.pre_encode(obs), acts)
    tau = math.exp(float(model.estimate_log_tau.detach()))
    expected = r_head - ((acts[:, :6] - cache.expert) ** 2).sum(-1) / (2 * tau ** 2)
    torch.testing.assert_close(r, expected, atol=1e-4, rtol=1e-5)
    # score form "head" at test time: the same model ranks by its reward head alone, directions unchanged
    model.set_score_form("head")
    r_h, d_h = model.score(cache, acts)
    torch.testing.assert_close(r_h, r_head, atol=1e-5, rtol=0)
    torch.testing.assert_close(d_h, d, atol=0, rtol=0)
    model.set_score_form(None)
    torch.testing.assert_close(model.score(cache, acts)[0], r, atol=0, rtol=0)
    with pytest.raises(ValueError, match='score form "estimate" needs a PRM trained with reward_form "estimate"'):
        head_only.set_score_form("estimate")
    with pytest.raises(ValueError, match="score form must be"):
        model.set_score_form("expert")
    with pytest.raises(ValueError, match='reward_form must be "head" or "estimate"'):
        PrmConfig.preset("tiny", reward_form="argmin")


def test_direction_form_estimate_points_at_the_expert_estimate(tiny_config):
    """direction_form "estimate": every candidate's direction is the unit way to the cached expert estimate, the
    cached score equals the full forward (shared prefix or not), and the reward is the head's, untouched."""
    import dataclasses

    from prm_helpers import sharpen

    torch.manual_seed(0)
    cfg = dataclasses.replace(tiny_config, lambda_expert=1.0, direction_form="estimate")
    model = sharpen(RoVerPrm(cfg, device="cpu", dtype="fp32")).eval()
    head = RoVerPrm(dataclasses.replace(cfg, direction_form="head"), device="cpu", dtype="fp32")
    head.load_state_dict(model.state_dict())
    head.eval()
    obs = make_obs(cfg, seed=3)
    cache = model.pre_encode(obs)
    acts = torch.from_numpy(_actions(12))
    acts[3, :6] = cache.expert  # at the estimate: no way to point, so the head's direction
    r, d = model.score(cache, acts)
    r_head, d_head = head.score(head.pre_encode(obs), acts)
    way = cache.expert - acts[:, :6]
    expected = way / way.norm(dim=-1, keepdim=True)
    expected[3] = d_head[3]
    torch.testing.assert_close(d, expected, atol=1e-5, rtol=0)
    assert (d - d_head).norm(dim=-1).max() > 0.1, "the head's directions must differ for this test to mean anything"
    torch.testing.assert_close(r, r_head, atol=0, rtol=0)
    batch = {k: (v[None] if k != "instruction" else [v]) for k, v in obs.items() if k != "time"}
    with torch.no_grad():
        for share in (False, True):
            _, df = model(batch, acts[None], share_prefix=share)
            torch.testing.assert_close(df[0], d, atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match='direction_form = "estimate" needs the expert head'):
        PrmConfig.preset("tiny", direction_form="estimate")
    with pytest.raises(ValueError, match='direction_form must be "head" or "estimate"'):
        PrmConfig.preset("tiny", direction_form="gradient", lambda_expert=1.0)
