"""`rover-drake train-verifier`: a locator, then a PRM through it, in one run folder that a rerun resumes."""

import json

import pytest
import torch

from rover_drake.cli import main as cli_main
from rover_drake.rollout.collect import collect
from rover_drake.verifiers.locator.modeling_locator import LocatorVerifier
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("verifier_data")
    collect("pick_place", "seen", 2, root / "pp", seed=20, progress=False)
    collect("push_button", "seen", 1, root / "pb", seed=20, progress=False)
    return [root / "pp", root / "pb"]


def test_the_chain_trains_a_prm_through_its_own_locator_and_resumes(folders, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train-verifier", "--data", *map(str, folders), "--out", str(out), "--epochs-locator", "1",
            "--epochs-head", "1", "--prm-preset", "tiny", "--prm-epochs", "1", "--subsample", "0.5",
            "--val-fraction", "0.34", "--colour-grounding", "replace", "--hue-rotation", "0.5"]
    assert cli_main(argv) == 0
    loc = LocatorVerifier.from_pretrained(out / "locator" / "final")
    assert loc.config.colour_grounding == "replace"
    assert json.loads((out / "locator" / "train_config.json").read_text())["hue_rotation"] == 0.5
    prm = RoVerPrm.from_pretrained(out / "prm" / "final", device="cpu")
    assert prm.config.perception == "locator" and prm.config.image_size == 128
    assert prm.config.perception_checkpoint == str(out / "locator" / "final")
    mine = prm.locator_perception.verifier.state_dict()
    assert all(torch.equal(mine[k], v) for k, v in loc.state_dict().items())  # the locator it trained, frozen
    timings = json.loads((out / "timings.json").read_text())
    assert set(timings) == {"locator", "prm"} and all(v > 0 for v in timings.values())
    # a rerun finds both stages finished and trains nothing
    before = (out / "prm" / "final" / "model.safetensors").stat().st_mtime_ns
    capsys.readouterr()
    assert cli_main(argv) == 0
    assert "training" not in capsys.readouterr().out
    assert (out / "prm" / "final" / "model.safetensors").stat().st_mtime_ns == before
