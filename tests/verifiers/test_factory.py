"""One contract (`verifiers.base.Verifier`) and one factory (`verifiers.factory.load_verifier`) for every verifier:
each implementation follows the protocol, a non-verifier is refused naming what it lacks, and every spec form loads
what it names (or says why not)."""

import json
import shutil

import numpy as np
import pytest
import torch

from rover_drake.paths import checkpoints_dir
from rover_drake.verifiers import Verifier, check_verifier, load_verifier
from rover_drake.verifiers.consensus_prior import ConsensusPrior
from rover_drake.verifiers.factory import bound_to, checkpoint_kind, describe_spec, resolve_spec
from rover_drake.verifiers.locator.modeling_locator import LocatorScorer, LocatorVerifier
from rover_drake.verifiers.prm.configuration_prm import PrmConfig
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
from rover_drake.verifiers.reference import ConsensusScorer, OracleScorer

LOCATOR = checkpoints_dir() / "locator"
PRM_SMALL = checkpoints_dir() / "prm_small"


@pytest.fixture(scope="module")
def tiny_prm_folder(tmp_path_factory):
    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp("factory") / "tiny"
    RoVerPrm(PrmConfig.preset("tiny")).save_pretrained(folder)
    return folder


def _implementations(tiny_prm_folder):
    prm = RoVerPrm.from_pretrained(tiny_prm_folder, device="cpu")
    return {
        "RoVerPrm": prm,
        "LocatorScorer": LocatorVerifier.from_pretrained(LOCATOR).for_task("pick_place"),
        "OracleScorer": OracleScorer("pick_place"),
        "ConsensusScorer": ConsensusScorer(4),
        "ConsensusPrior": ConsensusPrior(prm, 1.0),
    }


def test_every_verifier_follows_the_protocol(tiny_prm_folder):
    for name, verifier in _implementations(tiny_prm_folder).items():
        assert isinstance(verifier, Verifier), name
        check_verifier(verifier)  # no error
    # the ones that read the tick's proposals have the optional hook
    impls = _implementations(tiny_prm_folder)
    for name in ("RoVerPrm", "LocatorScorer", "ConsensusPrior"):
        assert callable(impls[name].condition), name


def test_a_non_verifier_is_refused_naming_the_missing_method():
    class EncodesOnly:
        def pre_encode(self, obs):
            return None

    class BadCondition(EncodesOnly):
        condition = 3

        def score(self, cache, actions):
            return np.zeros(len(actions)), np.zeros((len(actions), 6))

    assert not isinstance(object(), Verifier) and not isinstance(EncodesOnly(), Verifier)
    with pytest.raises(ValueError, match=r"object is not a verifier: it needs pre_encode\(\)"):
        check_verifier(object())
    with pytest.raises(ValueError, match=r"EncodesOnly is not a verifier: it needs score\(\)"):
        check_verifier(EncodesOnly())
    with pytest.raises(ValueError, match=r"BadCondition.condition must be a method"):
        check_verifier(BadCondition())


def test_a_checkpoint_folder_loads_by_its_kind(tiny_prm_folder):
    prm, note = load_verifier(str(tiny_prm_folder), dtype="fp32", score_form="head")
    assert isinstance(prm, RoVerPrm) and note == f"PRM checkpoint {tiny_prm_folder}" and prm.score_form == "head"
    loc, note = load_verifier(LOCATOR, task="stack_bowls")
    assert isinstance(loc, LocatorScorer) and loc.task == "stack_bowls"
    assert note == f"locator verifier {LOCATOR} (stack_bowls)"
    assert checkpoint_kind(LOCATOR) == "locator" and checkpoint_kind(tiny_prm_folder) == "prm"
    with pytest.raises(ValueError, match="bound to one task: pass task="):
        load_verifier(LOCATOR)
    with pytest.raises(ValueError, match="own rule.*score_form and consensus_prior are for PRM checkpoints"):
        load_verifier(LOCATOR, task="pick_place", consensus_prior=0.5)
    with pytest.raises(ValueError, match="own rule"):
        load_verifier(LOCATOR, task="pick_place", score_form="head")
    wrapped, note = load_verifier(str(tiny_prm_folder), consensus_prior=2.0)
    assert isinstance(wrapped, ConsensusPrior) and wrapped.weight == 2.0 and "consensus prior of weight 2" in note
    with pytest.raises(ValueError, match="is a locator verifier; this takes prm verifiers"):
        load_verifier(LOCATOR, task="pick_place", kinds=("prm",))


def test_the_words_name_the_reference_scorers_and_the_shipped_prm():
    oracle, note = load_verifier("oracle", task="push_button")
    assert isinstance(oracle, OracleScorer) and oracle.task.name == "push_button" and note.startswith("oracle")
    consensus, note = load_verifier("consensus", num_proposals=6)
    assert isinstance(consensus, ConsensusScorer) and consensus.num_proposals == 6 and note.startswith("consensus")
    with pytest.raises(ValueError, match="oracle verifier .* bound to one task"):
        load_verifier("oracle")
    with pytest.raises(ValueError, match="needs num_proposals"):
        load_verifier("consensus")
    with pytest.raises(ValueError, match="score_form and consensus_prior are for PRM checkpoints"):
        load_verifier("consensus", num_proposals=4, consensus_prior=1.0)
    with pytest.raises(ValueError, match="float64; dtype must be"):
        load_verifier("oracle", task="pick_place", dtype="bf16")
    prm, note = load_verifier("prm", dtype="fp32")
    assert isinstance(prm, RoVerPrm) and note == f"trained PRM checkpoint {PRM_SMALL}"


def test_the_default_is_the_shipped_locator_then_the_shipped_prm_then_an_untrained_one(tmp_path, monkeypatch,
                                                                                       tiny_prm_folder):
    loc, note = load_verifier(None, task="pick_place")
    assert isinstance(loc, LocatorScorer)
    assert note == f"the default verifier: locator verifier {LOCATOR} (pick_place)"
    assert resolve_spec(None) == ("locator", LOCATOR) and describe_spec(None) == (LOCATOR, str(LOCATOR))
    models = tmp_path / "models"
    (models / "checkpoints").mkdir(parents=True)
    (models / "package.xml").write_text("<package/>")
    monkeypatch.setenv("ROVER_DRAKE_MODELS", str(models))
    shutil.copytree(tiny_prm_folder, models / "checkpoints" / "my_prm")
    prm, note = load_verifier(None, task="pick_place")
    assert isinstance(prm, RoVerPrm)
    assert note == ("the default verifier: no locator verifier at models/checkpoints/locator; trained PRM "
                    f"checkpoint {models / 'checkpoints' / 'my_prm'}")
    shutil.rmtree(models / "checkpoints" / "my_prm")
    prm, note = load_verifier(None)  # a PRM is bound to no task
    assert isinstance(prm, RoVerPrm) and "no locator verifier" in note and "UNTRAINED" in note
    assert describe_spec(None) == (None, "an untrained PRM (no checkpoint)")


def test_a_bad_spec_names_the_value_and_the_forms(tmp_path):
    for spec in ("no/such/folder", "orcale"):
        with pytest.raises(FileNotFoundError, match=f"verifier '{spec}' is neither a checkpoint folder nor a known "
                                                    "word; expected a checkpoint folder .* 'consensus', 'oracle'"):
            load_verifier(spec)
    with pytest.raises(ValueError, match="verifier 3: expected a checkpoint folder"):
        load_verifier(3)
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="has no config.json"):
        load_verifier(tmp_path / "empty")
    (tmp_path / "odd").mkdir()
    (tmp_path / "odd" / "config.json").write_text(json.dumps({"kind": "tree"}))
    with pytest.raises(ValueError, match="unknown verifier kind 'tree'"):
        load_verifier(tmp_path / "odd")


def test_bound_to_says_what_a_caller_must_load_one_verifier_per(tiny_prm_folder, tmp_path):
    assert bound_to(str(tiny_prm_folder)) == frozenset()
    assert bound_to(LOCATOR) == bound_to("oracle") == {"task"}
    assert bound_to("consensus") == {"num_proposals"}
    prior = tmp_path / "prior.json"
    prior.write_text("{}")
    assert bound_to(str(tiny_prm_folder), str(prior)) == {"task"}
