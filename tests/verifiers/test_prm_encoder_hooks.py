"""Plugging local (e.g. MAE / CLIP) encoder weights into the PRM."""

import copy

import pytest
import torch
from safetensors.torch import save_file

from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm

from prm_helpers import make_obs, sharpen

ACTIONS = torch.tensor([[0.1, -0.2, 0.3, 0.0, 0.1, -0.1, 1.0], [-0.3, 0.2, 0.0, 0.1, 0.0, 0.2, -1.0]])


def _model(seed: int) -> RoVerPrm:
    torch.manual_seed(seed)
    cfg = PrmConfig.preset("tiny", image_size=32, patch_size=8)
    return sharpen(RoVerPrm(cfg, device="cpu", dtype="fp32").eval(), seed=seed)


def test_text_weights_from_safetensors_change_scores_and_freeze(tmp_path):
    a, b = _model(0), _model(1)
    obs = make_obs(a.config)
    before = a.score(a.pre_encode(obs), ACTIONS)[0]  # also fills the per-instruction text cache
    path = tmp_path / "text.safetensors"
    save_file({k: v.contiguous() for k, v in b.text.state_dict().items()}, str(path))
    a.set_text_encoder(path, freeze=True)
    assert all(not p.requires_grad for p in a.text.parameters())
    after = a.score(a.pre_encode(obs), ACTIONS)[0]
    # The cached text feature of the old encoder must not survive the swap.
    reference = copy.deepcopy(a)
    reference._text_cache.clear()
    assert torch.allclose(after, reference.score(reference.pre_encode(obs), ACTIONS)[0], atol=1e-6)
    assert not torch.allclose(before, after, atol=1e-4)


def test_vision_module_swap_and_width_check():
    a, b = _model(0), _model(1)
    obs = make_obs(a.config)
    before = a.score(a.pre_encode(obs), ACTIONS)[0]
    a.set_vision_encoder(copy.deepcopy(b.vision))
    assert not torch.allclose(before, a.score(a.pre_encode(obs), ACTIONS)[0], atol=1e-4)

    class Narrow(torch.nn.Module):
        width = 7

    with pytest.raises(ValueError, match="width"):
        a.set_vision_encoder(Narrow())


def test_mismatched_encoder_file_is_refused(tmp_path):
    a = _model(0)
    path = tmp_path / "bad.safetensors"
    save_file({"not_a_weight": torch.zeros(3)}, str(path))
    with pytest.raises(ValueError, match=r"encoder weights do not match TextEncoder: missing \['blocks\.0\..*"
                                         r"unexpected \['not_a_weight'\]"):
        a.set_text_encoder(path)
    with pytest.raises(FileNotFoundError, match=r"encoder weights not found: .*missing\.safetensors"):
        a.set_vision_encoder(tmp_path / "missing.safetensors")
