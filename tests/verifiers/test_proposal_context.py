"""PrmConfig.proposal_context: the base policy's proposals as a prefix token, exact through the cache, and refused
where they are missing or malformed."""

import dataclasses

import numpy as np
import pytest
import torch

from rover_drake.verifiers.prm.modeling_prm import RoVerPrm, proposal_summary

from prm_helpers import make_obs, sharpen


@pytest.fixture(scope="module")
def context_model(tiny_config) -> RoVerPrm:
    torch.manual_seed(0)
    cfg = dataclasses.replace(tiny_config, proposal_context=True, reward_form="estimate", lambda_expert=1.0)
    return sharpen(RoVerPrm(cfg, device="cpu", dtype="fp32")).eval()


def _proposals(n: int = 8, seed: int = 5, scale: float = 0.4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = (rng.uniform(-0.5, 0.5, 7) + scale * rng.standard_normal((n, 7))).astype(np.float32)
    p[:, 6] = 1.0
    return p


def _batch(obs: dict, copies: int = 1) -> dict:
    out = {k: np.stack([obs[k]] * copies) for k in ("overhead", "wrist", "state")}
    out["instruction"] = [obs["instruction"]] * copies
    return out


def test_summary_is_the_clipped_poses_mean_and_spread():
    p = torch.tensor([[[0.2, 0, 0, 0, 0, 0, 1], [0.4, 0, 0, 0, 0, 3.0, -1]]])
    s = proposal_summary(p)
    assert s.shape == (1, 12)
    torch.testing.assert_close(s[0, :6], torch.tensor([0.3, 0, 0, 0, 0, 0.5]))  # yaw 3.0 clipped to 1
    torch.testing.assert_close(s[0, 6:], torch.tensor([0.1, 0, 0, 0, 0, 0.5]))


def test_the_token_ends_the_prefix_and_the_cached_scores_equal_the_full_forward(context_model):
    cfg = context_model.config
    assert cfg.prefix_len == cfg.observation_len + 1
    obs, props = make_obs(cfg, seed=1), _proposals()
    acts = np.random.default_rng(2).uniform(-1, 1, (13, 7)).astype(np.float32)
    cache = context_model.pre_encode(obs)
    assert cache.keys.shape[2] == cfg.observation_len and cache.expert is None
    cond = context_model.condition(cache, props)
    assert cond.keys.shape[2] == cfg.prefix_len
    torch.testing.assert_close(cond.keys[:, :, :-1], cache.keys, atol=0, rtol=0)  # causal: earlier tokens unchanged
    r, d = context_model.score(cond, acts, chunk_size=4)
    with torch.no_grad():
        for share in (False, True):
            rf, df, ef = context_model(_batch(obs, 2), np.stack([acts, acts]), share_prefix=share,
                                       return_expert=True, proposals=np.stack([props, props]))
            torch.testing.assert_close(r, rf[1], atol=2e-4, rtol=1e-6)  # rewards here are O(100)
            torch.testing.assert_close(d, df[0], atol=1e-5, rtol=0)
            torch.testing.assert_close(cond.expert, ef[0], atol=1e-5, rtol=0)
    # pre_encode(proposals=) is the same as conditioning afterwards
    r2, _ = context_model.score(context_model.pre_encode(obs, proposals=props), acts, chunk_size=4)
    torch.testing.assert_close(r2, r, atol=0, rtol=0)
    # other proposals, other scores; and the cache they were conditioned on stays as it was
    r3, _ = context_model.score(context_model.condition(cache, props + 0.2), acts)
    assert (r3 - r).abs().max() > 1e-2
    assert cache.context is None and cache.keys.shape[2] == cfg.observation_len


def test_the_expert_estimate_corrects_the_proposals_mean_and_starts_at_it(context_model):
    """Untrained, the estimate is the proposals' mean pose (consensus's point); trained, a correction to it."""
    model = RoVerPrm(context_model.config, device="cpu", dtype="fp32").eval()
    props = _proposals()
    obs = make_obs(model.config, seed=1)
    mean = torch.from_numpy(props[:, :6].clip(-1, 1).mean(0))
    torch.testing.assert_close(model.condition(model.pre_encode(obs), props).expert, mean, atol=1e-6, rtol=0)
    with torch.no_grad():
        model.expert_head.bias.copy_(torch.arange(6.0) / 10)
    torch.testing.assert_close(model.condition(model.pre_encode(obs), props).expert, mean + torch.arange(6.0) / 10,
                               atol=1e-6, rtol=0)


def test_missing_or_bad_proposals_are_refused(context_model, tiny_model):
    cfg = context_model.config
    obs = make_obs(cfg, seed=1)
    acts = np.zeros((3, 7), dtype=np.float32)
    cache = context_model.pre_encode(obs)
    with pytest.raises(ValueError, match="conditions on the base policy's proposals"):
        context_model.score(cache, acts)
    with pytest.raises(ValueError, match="conditions on the base policy's proposals"):
        context_model(_batch(obs), acts[None])
    bad = _proposals()
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match="proposals must be finite"):
        context_model.condition(cache, bad)
    with pytest.raises(ValueError, match=r"proposals must have shape \[N >= 1, 7\]"):
        context_model.condition(cache, np.zeros((8, 6), dtype=np.float32))
    with pytest.raises(ValueError, match=r"proposals must have shape \[2, N >= 1, 7\]"):
        context_model(_batch(obs, 2), np.stack([acts, acts]), proposals=_proposals()[None])
    cond = context_model.condition(cache, _proposals())
    with pytest.raises(ValueError, match="conditioned on proposals already"):
        context_model.condition(cond, _proposals())
    # a PRM without proposal context ignores them: the same cache, the same scores
    assert context_model.needs_proposals and not tiny_model.needs_proposals
    plain = tiny_model.pre_encode(make_obs(tiny_model.config, seed=1))
    assert tiny_model.condition(plain, _proposals()) is plain
    with pytest.raises(ValueError, match="prefix tokens"):  # a cache of another PRM's layout
        context_model.score(dataclasses.replace(cond, keys=cond.keys[:, :, :-1], values=cond.values[:, :, :-1]),
                            acts)


def test_training_sees_only_ticks_with_proposals_and_learns_the_token(context_model):
    from rover_drake.verifiers.prm.dataset import synthetic_steps
    from rover_drake.verifiers.prm.train import train_prm

    cfg = dataclasses.replace(context_model.config, epochs=1, batch_size=8, policy_tuple_fraction=0.5)
    data = synthetic_steps(48, image_size=cfg.image_size, seed=0, episode_length=8)
    rng = np.random.default_rng(0)
    props = np.full((len(data), 4, 7), np.nan, dtype=np.float32)
    has = np.arange(len(data)) % 3 != 0  # a third of the ticks carry none
    props[has] = data.action[has, None] + 0.1 * rng.standard_normal((int(has.sum()), 4, 7))
    data.proposals = props
    train, val = data.split_by_episode(0.25, seed=0)
    torch.manual_seed(0)
    res = train_prm(cfg, train, val, progress=False)
    (row,) = res.history
    assert row["val_policy_ticks"] == int(val.has_proposals.sum())  # every validated tick carries proposals
    torch.manual_seed(cfg.seed)  # train_prm's own initial weights
    start = RoVerPrm(cfg, device="cpu")
    assert (res.model.context_embed.weight - start.context_embed.weight).abs().max() > 1e-4
    data.proposals = None
    with pytest.raises(ValueError, match="proposal_context needs ticks with recorded proposals"):
        train_prm(cfg, *data.split_by_episode(0.25, seed=0), progress=False)
