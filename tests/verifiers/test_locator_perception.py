"""The PRM seeing through a frozen locator (PrmConfig.perception = "locator")."""

import argparse

import numpy as np
import pytest
import torch

from prm_helpers import make_obs, sharpen
from rover_drake.verifiers.locator.configuration_locator import LocatorConfig
from rover_drake.verifiers.locator.modeling_locator import LocatorVerifier, word_ids
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.locator_perception import GEOMETRY_DIM, LocatorPerception
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm

TASKS = ["pick_place", "stack_bowls"]


def locator_folder(folder, seed=0, **overrides):
    """A small untrained locator, weights perturbed so that its points and features vary with the frame."""
    torch.manual_seed(seed)
    v = LocatorVerifier(LocatorConfig.from_scenario(**{"tasks": TASKS, "width": 16, "head_width": 32, **overrides}))
    with torch.no_grad():
        for p in v.parameters():
            p.add_(0.3 * torch.randn_like(p))
    v.save_pretrained(folder)
    return folder


def locator_prm_config(folder, **overrides):
    return PrmConfig.preset("tiny", image_size=128, perception="locator", perception_checkpoint=str(folder),
                            perception_config=LocatorPerception.config_of(folder), **overrides)


@pytest.fixture(scope="module")
def loc_folder(tmp_path_factory):
    return locator_folder(tmp_path_factory.mktemp("loc") / "loc")


@pytest.fixture(scope="module")
def loc_prm(loc_folder):
    torch.manual_seed(0)
    model = sharpen(RoVerPrm(locator_prm_config(loc_folder, lambda_expert=1.0), device="cpu", dtype="fp32"))
    model.locator_perception.load_locator_weights(loc_folder)
    return model.eval()


def _batch(obs_list):
    batch = {k: np.stack([o[k] for o in obs_list]) for k in ("overhead", "wrist", "state")}
    batch["instruction"] = [o["instruction"] for o in obs_list]
    return batch


def test_the_tokens_are_the_locators_points_offsets_features_and_estimates(loc_prm, loc_folder):
    cfg = loc_prm.config
    assert cfg.prefix_len == 6  # text, state, geometry, object, place, estimates
    ref = LocatorVerifier.from_pretrained(loc_folder)
    obs = [make_obs(cfg, seed=s, instruction=t) for s, t in ((1, "put the red block in the blue square"),
                                                             (2, "stack the green bowl in the yellow bowl"))]
    images, state, instructions = loc_prm._check_obs(_batch(obs), batched=True)
    geometry, pooled, est = loc_prm.locator_perception(images, instructions, state)
    assert geometry.shape == (2, GEOMETRY_DIM) and pooled.shape == (2, 2, 16) and est.shape == (2, 6 * len(TASKS))
    frames = np.stack([o["overhead"] for o in obs])
    for i, task in enumerate(TASKS):
        pts, e = ref.estimate(frames, instructions, state.numpy(), np.full(2, i))
        np.testing.assert_allclose(est[:, 6 * i:6 * (i + 1)].numpy(), e, atol=1e-5)
    np.testing.assert_allclose(geometry[:, :4].numpy(), pts.reshape(2, 4), atol=1e-6)
    tool = state.numpy()[:, None, :2]
    np.testing.assert_allclose(geometry[:, 4:8].numpy(), ((pts - tool) * 10).reshape(2, 4), atol=1e-5)
    np.testing.assert_allclose(geometry[:, 8:10].numpy(), (pts[:, 1] - pts[:, 0]) * 10, atol=1e-5)
    assert np.all(geometry[:, 10:].numpy() > 0)  # attention spreads
    # the pooled features are the last feature map under each keypoint's attention
    with torch.no_grad():
        img = torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255
        words = torch.tensor([word_ids(t, ref.config) for t in instructions])
        _, logatt, feats = ref.loc.features(img, words)
    torch.testing.assert_close(pooled, logatt.exp() @ feats.transpose(1, 2), atol=1e-6, rtol=0)
    assert float(pooled.abs().max()) > 1e-3
    # the words move the points (the locator is FiLM-conditioned on them)
    moved, _, _ = loc_prm.locator_perception(images[:1], ["put the blue block in the red square"], state[:1])
    assert float((moved[0, :4] - geometry[0, :4]).abs().max()) > 1e-4


def test_prefix_cache_equals_the_full_forward_and_the_checkpoint_is_self_contained(loc_prm, tmp_path):
    cfg = loc_prm.config
    obs = make_obs(cfg, seed=3)
    acts = torch.from_numpy(np.random.default_rng(0).uniform(-1, 1, (12, 7)).astype(np.float32))
    r, d = loc_prm.score(loc_prm.pre_encode(obs), acts)
    rf, df = loc_prm(_batch([obs]), acts[None])
    torch.testing.assert_close(r, rf[0], atol=1e-5, rtol=0)
    torch.testing.assert_close(d, df[0], atol=1e-5, rtol=0)
    assert float(r.std()) > 1e-3
    # the shared-prefix training forward is the same function
    rs, ds = loc_prm(_batch([obs]), acts[None], share_prefix=True)
    torch.testing.assert_close(rs, rf, atol=1e-5, rtol=0)
    # the locator travels inside the PRM checkpoint: a fresh PRM of the config alone scores differently until loaded
    saved = loc_prm.save_pretrained(tmp_path / "prm")
    loaded = RoVerPrm.from_pretrained(saved, device="cpu", dtype="fp32")
    r2, _ = loaded.score(loaded.pre_encode(obs), acts)
    assert torch.equal(r, r2)
    fresh = RoVerPrm(cfg, device="cpu", dtype="fp32").eval()
    fresh.load_state_dict({k: v for k, v in loc_prm.state_dict().items() if not k.startswith("locator_perception.")},
                          strict=False)
    r3, _ = fresh.score(fresh.pre_encode(obs), acts)
    assert float((r3 - r).abs().max()) > 1e-4


def test_the_locator_computes_in_fp32_inside_the_low_precision_twin(loc_prm):
    obs = make_obs(loc_prm.config, seed=4)
    loc_prm.pre_encode(obs, dtype=torch.bfloat16)
    twin = loc_prm._twin_cache[torch.bfloat16][1]
    assert next(twin.blocks.parameters()).dtype == torch.bfloat16
    assert all(p.dtype == torch.float32 for p in twin.locator_perception.parameters())
    images, state, instructions = loc_prm._check_obs(obs, batched=False)
    a = loc_prm.locator_perception(images, instructions, state)
    b = twin.locator_perception(images, instructions, state.bfloat16())
    for x, y in zip(a, b):
        torch.testing.assert_close(x, y, atol=1e-2, rtol=0)  # the state's bf16 rounding moves the offsets only
    torch.testing.assert_close(a[0][:, :4], b[0][:, :4], atol=0, rtol=0)  # the points exactly


def test_the_locator_stays_frozen_while_its_tokens_train(loc_prm):
    loc_prm.train()
    try:
        assert not loc_prm.locator_perception.training
        loc_prm.zero_grad(set_to_none=True)
        obs = [make_obs(loc_prm.config, seed=s) for s in range(2)]
        r, d, est = loc_prm(_batch(obs), torch.zeros(2, 3, 7), share_prefix=True, return_expert=True)
        (r.sum() + d.sum() + est.sum()).backward()
        assert all(p.grad is None for p in loc_prm.locator_perception.parameters())
        assert all(p.grad is not None for p in loc_prm.locator_tokens.parameters())
    finally:
        loc_prm.zero_grad(set_to_none=True)
        loc_prm.eval()


def test_training_lowers_the_loss(loc_folder):
    """The paper's losses through the locator's tokens: steps on a small synthetic set lower its loss on fixed
    anchor tuples; train_prm loads the locator that config.perception_checkpoint names, and keeps it."""
    from rover_drake.verifiers.prm.dataset import synthetic_steps
    from rover_drake.verifiers.prm.losses import total_loss
    from rover_drake.verifiers.prm.sampling import direction_targets, rmse_to_expert
    from rover_drake.verifiers.prm.train import _tuples, make_optimizer, train_prm, train_step

    cfg = locator_prm_config(loc_folder, epochs=1, batch_size=16, warmup_steps=1, dropout=0.0, seed=0)
    data = synthetic_steps(32, image_size=128, seed=0)
    res = train_prm(cfg, data, data, progress=False, max_steps_per_epoch=1)
    model = res.model
    ref = LocatorVerifier.from_pretrained(loc_folder).state_dict()
    assert all(torch.equal(model.locator_perception.verifier.state_dict()[k].cpu(), v) for k, v in ref.items())
    obs, expert = data.batch(np.arange(32))
    expert = torch.from_numpy(expert)

    def loss() -> float:
        model.eval()
        acts = _tuples(cfg, expert, torch.Generator().manual_seed(7))[0].actions
        with torch.no_grad():
            r, d = model(obs, acts, share_prefix=True)
        return float(total_loss(r, d, rmse_to_expert(expert, acts), direction_targets(expert, acts), 1.0, 1.0)["loss"])

    before = loss()
    opt = make_optimizer(model, cfg)
    gen = torch.Generator().manual_seed(0)
    model.train()
    for _ in range(60):
        train_step(model, opt, obs, expert, cfg, gen)
    after = loss()
    assert after < 0.85 * before, (before, after)
    assert all(torch.equal(model.locator_perception.verifier.state_dict()[k].cpu(), v) for k, v in ref.items())


def test_fine_tuning_can_swap_in_another_locator(loc_prm, loc_folder, tmp_path):
    from rover_drake.verifiers.prm.dataset import synthetic_steps
    from rover_drake.verifiers.prm.train import train_prm

    start = loc_prm.save_pretrained(tmp_path / "prm")
    other = locator_folder(tmp_path / "other", seed=1)
    data = synthetic_steps(20, image_size=128, seed=0)
    tuned = train_prm(loc_prm.config, data, data, progress=False, max_steps_per_epoch=0, init_from=start,
                      perception_from=other).model
    new = LocatorVerifier.from_pretrained(other).state_dict()
    assert all(torch.equal(tuned.locator_perception.verifier.state_dict()[k].cpu(), v) for k, v in new.items())
    kept = {k: v for k, v in loc_prm.state_dict().items() if not k.startswith("locator_perception.")}
    assert all(torch.equal(tuned.state_dict()[k].cpu(), v.cpu()) for k, v in kept.items())


def test_train_prm_tells_a_locator_folder_from_a_policys(loc_folder, tmp_path):
    from rover_drake.verifiers.prm.train import add_arguments, config_from_args

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--synthetic", "--out", str(tmp_path / "run"), "--preset", "tiny",
                              "--set", "image_size=128", "--perception-checkpoint", str(loc_folder)])
    cfg = config_from_args(args)
    assert cfg.perception == "locator" and cfg.perception_config["kind"] == "locator"
    assert cfg.perception_config["width"] == 16 and cfg.perception_checkpoint == str(loc_folder)
    args = parser.parse_args(["--synthetic", "--out", str(tmp_path / "run"), "--perception-checkpoint",
                              str(tmp_path / "nowhere")])
    with pytest.raises(FileNotFoundError, match="no config.json"):
        config_from_args(args)


def test_bad_configs_are_refused_by_name(loc_folder, tmp_path):
    lc = LocatorPerception.config_of(loc_folder)
    with pytest.raises(ValueError, match="needs perception_config"):
        PrmConfig.preset("tiny", image_size=128, perception="locator")
    with pytest.raises(ValueError, match='kind "locator"'):
        PrmConfig.preset("tiny", image_size=128, perception="locator", perception_config={"image_size": 128})
    with pytest.raises(ValueError, match=r"image_size=64 must equal the locator's image_size \(128\)"):
        PrmConfig.preset("tiny", image_size=64, perception="locator", perception_config=lc)
    with pytest.raises(ValueError, match='"vit", "dp" or "locator"'):
        PrmConfig.preset("tiny", perception="keypoints")
    with pytest.raises(ValueError, match='locator_absolute = False needs perception = "locator"'):
        PrmConfig.preset("tiny", locator_absolute=False)
    with pytest.raises(ValueError, match="unknown fields"):
        RoVerPrm(PrmConfig.preset("tiny", image_size=128, perception="locator",
                                  perception_config={**lc, "colour": 1}), device="cpu")
    # a locator of another shape is refused with the fields that differ
    other = locator_folder(tmp_path / "wide", width=24)
    prm = RoVerPrm(PrmConfig.preset("tiny", image_size=128, perception="locator", perception_config=lc), device="cpu")
    with pytest.raises(ValueError, match=r"differs from this PRM's perception_config in \['width'\]"):
        prm.locator_perception.load_locator_weights(other)


def test_without_absolute_positions_the_prefix_reads_only_where_things_are_from_each_other(loc_prm, loc_folder):
    """locator_absolute = False: moving the tool and the keypoints' table x, y (offsets kept) leaves the prefix as
    it was; moving an offset does not. With the default, the absolute values reach the prefix."""
    rel = RoVerPrm(locator_prm_config(loc_folder, lambda_expert=1.0, locator_absolute=False), device="cpu",
                   dtype="fp32")
    rel.load_state_dict(loc_prm.state_dict())
    rel.eval()
    obs = _batch([make_obs(rel.config, seed=3)])
    images, state, instructions = rel._check_obs(obs, batched=True)
    seen = rel.locator_perception(images, instructions, state)

    def tokens(model, state_shift=0.0, absolute_shift=0.0, offset_shift=0.0):
        geometry = seen[0].clone()
        geometry[:, :4] += absolute_shift
        geometry[:, 4:8] += offset_shift
        moved = {**obs, "state": obs["state"].copy()}
        moved["state"][:, :2] += state_shift
        real = model.locator_perception.forward
        model.locator_perception.forward = lambda *a: (geometry, seen[1], seen[2])  # what a moved scene would give
        try:
            with torch.no_grad():
                return model.encode_observation(moved)
        finally:
            model.locator_perception.forward = real

    base = tokens(rel)
    torch.testing.assert_close(tokens(rel, state_shift=0.1, absolute_shift=0.1), base, atol=0, rtol=0)
    assert float((tokens(rel, offset_shift=0.5) - base).abs().max()) > 1e-3
    ref = tokens(loc_prm)
    assert float((tokens(loc_prm, state_shift=0.1) - ref).abs().max()) > 1e-3
    assert float((tokens(loc_prm, absolute_shift=0.1) - ref).abs().max()) > 1e-3
