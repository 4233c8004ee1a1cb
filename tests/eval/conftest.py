import pytest


@pytest.fixture(scope="session")
def tiny_prm_dir(tmp_path_factory):
    """A tiny untrained PRM checkpoint folder (the eval jobs load PRMs by folder)."""
    import torch

    from rover_drake.verifiers.prm.configuration_prm import PrmConfig
    from rover_drake.verifiers.prm.modeling_prm import RoVerPrm

    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp("prm") / "tiny_prm"
    RoVerPrm(PrmConfig.preset("tiny", image_size=128, patch_size=16)).save_pretrained(folder)
    return str(folder)
