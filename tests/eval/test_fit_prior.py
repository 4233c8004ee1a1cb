"""`rover-drake fit-consensus-prior`: ticks of real recorded episodes, the fit, the prior file, and ranking under it."""

import argparse
import json

import numpy as np
import pytest

from rover_drake.eval.action_analysis import RecordedExpertNoise
from rover_drake.eval.fit_prior import collect_ticks, fit_from_ticks
from rover_drake.verifiers.prm.dataset import synthetic_expert, synthetic_steps


def _episodes(tmp_path, image_size=32):
    from rover_drake.data import EpisodeDataset
    from rover_drake.data.writer import open_dataset, write_episode

    steps = synthetic_steps(40, image_size=image_size, seed=3, episode_length=20)
    root = open_dataset(tmp_path / "demos", {"task": "pick_place", "condition": "seen", "seed": 0,
                                             "image_size": [image_size, image_size]})
    for ep in range(2):
        sl = slice(20 * ep, 20 * ep + 20)
        write_episode(root, ep, {"task": "pick_place", "condition": "seen", "seed": 7000 + ep,
                                 "instruction": "pick", "steps": 20, "success": True,
                                 "image_size": [image_size, image_size]},
                      {"overhead": steps.overhead[sl], "wrist": steps.wrist[sl], "state": steps.state[sl],
                       "action": steps.action[sl], "time": np.arange(20) * 0.1})
    return root, list(EpisodeDataset(root))


class _Cache:
    def __init__(self, expert):
        self.expert = expert


class _Estimator:
    """A PRM-like estimate of the synthetic expert plus a fixed offset in dy (and nothing else)."""

    def __init__(self, offset):
        self.offset = np.asarray(offset, dtype=np.float64)

    def pre_encode(self, obs):
        return _Cache(synthetic_expert(np.asarray(obs["state"], dtype=np.float32)[None])[0][:6] + self.offset)


def test_ticks_hold_the_estimate_the_clipped_proposals_mean_and_the_expert(tmp_path):
    _, episodes = _episodes(tmp_path)
    ticks = collect_ticks(_Estimator(np.zeros(6)), RecordedExpertNoise(0.3), episodes, n=8, stride=2, seed=0)
    r = ticks["pick_place"]
    assert r["estimate"].shape == r["mean"].shape == r["expert"].shape == (20, 6)
    expert = np.concatenate([ep.arrays()["action"][::2, :6] for ep in episodes])
    np.testing.assert_allclose(r["expert"], np.clip(expert, -1, 1))
    assert np.all(np.abs(r["mean"]) <= 1.0) and not np.allclose(r["mean"], r["expert"])  # noisy proposals
    # an exact estimate takes the whole blend (weight 0) in every dimension where the proposals err
    fit = fit_from_ticks(ticks)["pick_place"]
    assert fit["ticks"] == 20 and fit["blend"] == pytest.approx([1.0] * 6)
    assert fit["weights"] == pytest.approx([0.0] * 6)
    # an estimate off by a constant 0.5 in dy gets a smaller share there than in the others
    off = fit_from_ticks(collect_ticks(_Estimator([0, 0.5, 0, 0, 0, 0]), RecordedExpertNoise(0.3), episodes,
                                       seed=0))["pick_place"]
    assert off["blend"][1] < 0.5 < off["blend"][0] and off["weights"][1] > 1.0
    with pytest.raises(ValueError, match="stride"):
        collect_ticks(_Estimator(np.zeros(6)), RecordedExpertNoise(0.3), episodes, stride=0)


def test_the_cli_fits_a_prm_and_ranking_runs_under_its_file(tmp_path):
    """End to end on a tiny estimate-form PRM: the file names its task and the PRM's weights; prm-ranking and
    the loop settings read the task's weights from it."""
    import torch

    from rover_drake.checkpoints import weights_sha256
    from rover_drake.eval import fit_prior, ranking_share
    from rover_drake.verifiers.prm.configuration_prm import PrmConfig
    from rover_drake.verifiers.consensus_prior import ConsensusPrior
    from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
    from rover_drake.rollout.settings import LoopSettings, make_verifier

    torch.manual_seed(0)
    prm_dir = tmp_path / "prm"
    RoVerPrm(PrmConfig.preset("tiny", reward_form="estimate")).save_pretrained(prm_dir)
    root, _ = _episodes(tmp_path)
    out = tmp_path / "prior.json"
    p = argparse.ArgumentParser()
    fit_prior.add_arguments(p)
    assert fit_prior.run(p.parse_args(["--data", str(root), "--proposals", "scripted:0.3", "--verifier", str(prm_dir),
                                       "--out", str(out)])) == 0
    body = json.loads(out.read_text())
    assert set(body["weights"]) == {"pick_place"} and len(body["weights"]["pick_place"]) == 6
    assert body["prm_weights_sha256"] == weights_sha256(prm_dir) and body["seeds"] == [7000, 7001]
    assert body["fit"]["pick_place"]["ticks"] == 20
    prm, what = make_verifier(LoopSettings(task="pick_place", policy="scripted", verifier=str(prm_dir),
                                           consensus_prior=str(out), prm_dtype="fp32"))
    assert isinstance(prm, ConsensusPrior) and "consensus prior of" in what
    np.testing.assert_allclose(prm.weight, body["weights"]["pick_place"])
    with pytest.raises(ValueError, match="no weights for task 'stack_bowls'"):
        make_verifier(LoopSettings(task="stack_bowls", policy="scripted", verifier=str(prm_dir),
                                   consensus_prior=str(out)))
    q = argparse.ArgumentParser()
    ranking_share.add_arguments(q)
    rank_out = tmp_path / "rank"
    assert ranking_share.run(q.parse_args(["--data", str(root), "--proposals", "scripted:0.3", "--prm",
                                           str(prm_dir), "--consensus-prior", str(out), "--dtype", "fp32",
                                           "--out", str(rank_out)])) == 0
    from rover_drake.eval.runner import EvalConfig, _scorer

    cfg = EvalConfig(tasks=("pick_place/seen",), methods=("rover_dg",), verifier=str(prm_dir),
                     consensus_prior=str(out), dtype="fp32")
    scorer, _ = _scorer(cfg, "rover_dg", "pick_place", 8)
    np.testing.assert_allclose(scorer.weight, body["weights"]["pick_place"])  # bound to the cell's task
    report = json.loads((rank_out / "ranking.json").read_text())
    assert report["settings"]["consensus_prior"] == str(out) and report["settings"]["verifier"] == str(prm_dir)
    assert report["results"]["scripted:0.3"]["all"]["ticks"] == 20
