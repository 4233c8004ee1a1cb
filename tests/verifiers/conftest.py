import pytest
import torch

from prm_helpers import sharpen
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm


@pytest.fixture(scope="module")
def tiny_config() -> PrmConfig:
    return PrmConfig.preset("tiny", resampler_latents=9, num_layers=3)


@pytest.fixture(scope="module")
def tiny_model(tiny_config) -> RoVerPrm:
    torch.manual_seed(0)
    return sharpen(RoVerPrm(tiny_config, device="cpu", dtype="fp32")).eval()  # exact scores
