"""The PRM seeing through a Diffusion Policy's frozen image encoders (PrmConfig.perception = "dp")."""

import numpy as np
import pytest
import torch

from prm_helpers import make_obs, sharpen
from rover_drake.policies.diffusion.configuration_diffusion import DiffusionConfig
from rover_drake.policies.diffusion.modeling_diffusion import DiffusionModel, prepare_images, resize_images
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm


def perturbed_dp_folder(folder, seed=0, **overrides):
    """A tiny Diffusion Policy with instruction FiLM, weights perturbed so that its features are not ~0."""
    torch.manual_seed(seed)
    dp = DiffusionModel(DiffusionConfig.preset("tiny", image_film=True, **overrides), device="cpu")
    with torch.no_grad():
        for p in dp.parameters():
            p.add_(0.2 * torch.randn_like(p))
    return dp.save_pretrained(folder)


@pytest.fixture(scope="module")
def dp_folder(tmp_path_factory):
    """32 px; the PRM below sees 64 px, so features need a resize."""
    return perturbed_dp_folder(tmp_path_factory.mktemp("dp") / "dp")


@pytest.fixture(scope="module")
def dp_prm(dp_folder):
    cfg = PrmConfig.preset("tiny", image_size=64, perception="dp", perception_checkpoint=str(dp_folder), lambda_expert=1.0,
                           perception_config=DiffusionConfig.load(dp_folder / "config.json").to_dict())
    torch.manual_seed(0)
    model = sharpen(RoVerPrm(cfg, device="cpu", dtype="fp32"))
    model.dp_perception.load_policy_weights(dp_folder)
    return model.eval()


def test_features_are_the_policys_own(dp_prm, dp_folder):
    """The PRM's camera features equal the DP encoders' on the DP's own preprocessing (resize, [-1, 1])."""
    dp = DiffusionModel.from_pretrained(dp_folder, device="cpu").eval()
    obs = make_obs(dp_prm.config, seed=3, instruction="press the blue button")
    images, _, instructions = dp_prm._check_obs(obs, batched=False)
    feats = dp_prm.dp_perception(images, instructions)[0]
    with torch.no_grad():
        text = dp.text(instructions)
    for i, cam in enumerate(("overhead", "wrist")):
        x = resize_images(obs[cam], dp.config.image_size)[None].permute(0, 3, 1, 2).float().div(127.5).sub(1.0)
        with torch.no_grad():
            ref = dp.encoders[cam](x.contiguous(memory_format=torch.channels_last), text)[0]
        assert float(ref.abs().max()) > 1e-2
        torch.testing.assert_close(feats[i], ref, atol=1e-6, rtol=0)
    # the instruction reaches the features through the DP's FiLM
    other = dp_prm.dp_perception(images, ["put the red block in the bowl"])[0]
    assert float((other - feats).abs().max()) > 1e-4


def test_prefix_layout_cache_and_round_trip(dp_prm, tmp_path):
    cfg = dp_prm.config
    assert cfg.prefix_len == 4  # text, state, one token per camera
    obs = make_obs(cfg, seed=1)
    acts = torch.from_numpy(np.random.default_rng(0).uniform(-1, 1, (12, 7)).astype(np.float32))
    r, d = dp_prm.score(dp_prm.pre_encode(obs), acts)
    batch = {k: (v[None] if k != "instruction" else [v]) for k, v in obs.items() if k != "time"}
    rf, df = dp_prm(batch, acts[None])
    torch.testing.assert_close(r, rf[0], atol=1e-5, rtol=0)
    torch.testing.assert_close(d, df[0], atol=1e-5, rtol=0)
    assert float(r.std()) > 1e-3
    loaded = RoVerPrm.from_pretrained(dp_prm.save_pretrained(tmp_path / "prm"), device="cpu", dtype="fp32")
    r2, _ = loaded.score(loaded.pre_encode(obs), acts)
    assert torch.equal(r, r2)  # the encoders travel inside the PRM checkpoint


def test_the_policys_encoders_stay_frozen(dp_prm):
    dp_prm.train()
    try:
        assert not dp_prm.dp_perception.training  # frozen encoders stay in eval mode while the rest trains
        obs = [make_obs(dp_prm.config, seed=s) for s in range(2)]
        batch = {k: np.stack([o[k] for o in obs]) for k in ("overhead", "wrist", "state")}
        batch["instruction"] = [o["instruction"] for o in obs]
        dp_prm.zero_grad(set_to_none=True)
        r, d, est = dp_prm(batch, torch.zeros(2, 3, 7), share_prefix=True, return_expert=True)
        (r.sum() + d.sum() + est.sum()).backward()
        assert all(p.grad is None for p in dp_prm.dp_perception.parameters())
        assert all(p.grad is not None for p in dp_prm.camera_feature.parameters())
    finally:
        dp_prm.eval()


def test_config_errors_name_the_problem():
    with pytest.raises(ValueError, match='perception must be "vit", "dp" or "locator"'):
        PrmConfig.preset("tiny", perception="resnet")
    with pytest.raises(ValueError, match="needs perception_config"):
        PrmConfig.preset("tiny", perception="dp")
    with pytest.raises(ValueError, match="lambda_expert"):
        PrmConfig.preset("tiny", lambda_expert=-1.0)


def test_features_follow_the_policys_overhead_crop(tmp_path):
    """A DP trained on an overhead crop: the PRM's features are its encoders' on the same crop of the 128 px frame."""
    folder = perturbed_dp_folder(tmp_path / "dp", overhead_crop=(32, 32, 64))
    dp = DiffusionModel.from_pretrained(folder, device="cpu")
    cfg = PrmConfig.preset("tiny", image_size=128, perception="dp", perception_checkpoint=str(folder),
                           perception_config=DiffusionConfig.load(folder / "config.json").to_dict())
    prm = RoVerPrm(cfg, device="cpu", dtype="fp32").eval()
    prm.dp_perception.load_policy_weights(folder)
    obs = make_obs(cfg, seed=5, instruction="press the blue button")
    images, _, instructions = prm._check_obs(obs, batched=False)
    feats = prm.dp_perception(images, instructions)[0]
    dp.eval()
    with torch.no_grad():
        text = dp.text(instructions)
        x = prepare_images(obs["overhead"], "overhead", dp.config)[None].permute(0, 3, 1, 2).float().div(127.5).sub(1.0)
        ref = dp.encoders["overhead"](x.contiguous(memory_format=torch.channels_last), text)[0]
    torch.testing.assert_close(feats[0], ref, atol=1e-6, rtol=0)
    moved = dict(obs)
    moved["overhead"] = obs["overhead"].copy()
    moved["overhead"][:16] = 0  # outside the crop: the features do not change
    images2, _, _ = prm._check_obs(moved, batched=False)
    torch.testing.assert_close(prm.dp_perception(images2, instructions)[0], feats, atol=0, rtol=0)


def test_fine_tuning_can_swap_in_another_policys_encoders(dp_prm, dp_folder, tmp_path):
    """`train_prm(init_from=PRM, perception_from=DP)`: the DP's frozen encoders replace the checkpoint's own, and
    every other weight starts from the checkpoint; without init_from the option is refused by name."""
    from rover_drake.verifiers.prm.dataset import synthetic_steps
    from rover_drake.verifiers.prm.train import train_prm

    start = dp_prm.save_pretrained(tmp_path / "prm")
    other = perturbed_dp_folder(tmp_path / "other_dp", seed=1)
    data = synthetic_steps(40, image_size=dp_prm.config.image_size, seed=0)
    tuned = train_prm(dp_prm.config, data, data, progress=False, max_steps_per_epoch=0, init_from=start,
                      perception_from=other).model
    new_dp = DiffusionModel.from_pretrained(other, device="cpu")
    for name, p in new_dp.encoders.state_dict().items():
        torch.testing.assert_close(tuned.dp_perception.encoders.state_dict()[name], p, atol=0, rtol=0)
    assert any(not torch.equal(p, dp_prm.dp_perception.encoders.state_dict()[n])
               for n, p in new_dp.encoders.state_dict().items())  # the two policies' encoders differ
    old = {k: v for k, v in dp_prm.state_dict().items() if not k.startswith("dp_perception.")}
    assert all(torch.equal(tuned.state_dict()[k].cpu(), v.cpu()) for k, v in old.items())
    with pytest.raises(ValueError, match="perception_from"):
        train_prm(dp_prm.config, data, data, progress=False, max_steps_per_epoch=0, perception_from=other)
