"""analyze-actions: deviations of a policy from the expert, their statistics, plots and the sigma_base check."""

import json

import numpy as np
import pytest

from rover_drake.data import EpisodeDataset
from rover_drake.data.writer import open_dataset, write_episode
from rover_drake.eval.action_analysis import (RecordedExpertNoise, analyze, policy_observation, summarize)

HW = (6, 8)


def _dataset(root, episodes=3, T=12, instructions=None):
    root = open_dataset(root, {"task": "pick_place", "condition": "seen", "seed": 50000, "image_size": list(HW)})
    rng = np.random.default_rng(0)
    for i in range(episodes):
        arrays = {"overhead": rng.integers(0, 255, (T, *HW, 3), dtype=np.uint8),
                  "wrist": rng.integers(0, 255, (T, *HW, 3), dtype=np.uint8),
                  "state": rng.normal(size=(T, 8)).astype(np.float32),
                  "action": rng.uniform(-0.5, 0.5, (T, 7)).astype(np.float32), "time": np.arange(T) * 0.1}
        meta = {"task": "pick_place", "condition": "seen", "seed": 50000 + i, "instruction": (instructions or ["put it there"] * episodes)[i],
                "steps": T, "success": True, "image_size": list(HW)}
        write_episode(root, i, meta, arrays)
    return root


def test_scripted_noise_gives_its_own_spread_and_no_bias(tmp_path, saved_figures):
    root = _dataset(tmp_path / "d")
    r = analyze(RecordedExpertNoise(0.1), [root], tmp_path / "out", n=64, stride=1, label="noise 0.1",
                progress=False)
    for name, s in r["per_dimension"].items():
        assert abs(s["mean"]) < 0.02 and s["std"] == pytest.approx(0.1, rel=0.1), name
    # |N(0, 0.1^2 I3)| has median 0.1 * sqrt(chi2_3 median) = 0.154, so the paper's ratio (sigma_base 0.1 at a
    # median gap of 0.17) recommends 0.1 * 0.154 / 0.17 = 0.0905 for this noise
    assert r["gap_xyz"]["median"] == pytest.approx(0.154, rel=0.08)
    assert r["recommended_sigma_base"] == pytest.approx(0.0905, rel=0.08)
    proposals = 3 * 12 * 64
    assert json.loads((tmp_path / "out" / "analysis.json").read_text())["proposals"] == proposals
    for name in ("deviation_histograms.png", "deviation_scatter.png", "gap_distribution.png"):
        assert (tmp_path / "out" / name).stat().st_size > 5000
    # the plots show the summary's data: every proposal in each histogram and scatter, each dimension's mean and
    # std in its title, the median gap where the summary has it
    hists = saved_figures["deviation_histograms.png"].axes
    assert len(hists) == 6
    for ax, (name, s) in zip(hists, r["per_dimension"].items()):
        assert sum(p.get_height() for p in ax.patches) == proposals, name
        assert ax.get_title() == f"{name}: mean {s['mean']:+.3f}, std {s['std']:.3f}"
    scatter = saved_figures["deviation_scatter.png"].axes
    assert len(scatter) == 4 and all(len(ax.collections[0].get_offsets()) == proposals for ax in scatter)
    gap_ax = saved_figures["gap_distribution.png"].axes[0]
    assert sum(p.get_height() for p in gap_ax.patches) == proposals
    median_line = next(line for line in gap_ax.lines if line.get_label().startswith("median"))
    assert median_line.get_xdata()[0] == pytest.approx(r["gap_xyz"]["median"], abs=1e-12)


def test_history_is_stacked_oldest_first_with_the_first_tick_repeated(tmp_path):
    ep = next(iter(EpisodeDataset(_dataset(tmp_path / "d"))))
    a = ep.arrays()
    o0 = policy_observation(a, 0, "x", 2)
    o5 = policy_observation(a, 5, "x", 2)
    assert o0["state"].shape == (2, 8) and np.array_equal(o0["state"][0], o0["state"][1])
    assert np.array_equal(o5["state"], a["state"][[4, 5]]) and o5["overhead"].shape == (2, *HW, 3)
    assert policy_observation(a, 5, "x", 1)["state"].shape == (8,)


def test_summary_of_a_known_deviation():
    d = np.zeros((4, 6))
    d[:, 0] = [0.3, 0.3, 0.3, 0.3]
    r = summarize(d)
    assert r["gap_xyz"]["median"] == pytest.approx(0.3) and r["per_dimension"]["dx"]["mean"] == pytest.approx(0.3)
    assert r["sigma_base_0.1_holds"] is True
    # the paper's own pair: a median translation gap of 0.17 gets its sigma_base of 0.1, and it scales with the gap
    paper = np.zeros((5, 6))
    paper[:, 1] = 0.17
    assert summarize(paper)["recommended_sigma_base"] == pytest.approx(0.1)
    assert summarize(2 * paper)["recommended_sigma_base"] == pytest.approx(0.2)
    assert summarize(paper / 2)["sigma_base_0.1_holds"] is False  # 0.085 < 0.1


class _Listener:
    """Knows each recorded state's instruction: gives the expert action plus noise when told it, and the same
    noise around the negated expert action when told another: it follows its instruction."""

    frame, chunk_length, n_obs_steps = "world", 1, 1

    def __init__(self, root):
        self.told = {ep.arrays()["state"][t].tobytes(): ep.instruction for ep in EpisodeDataset(root)
                     for t in range(len(ep))}

    def predict_action(self, obs, n, rng):
        sign = 1 if self.told[np.asarray(obs["state"]).tobytes()] == obs["instruction"] else -1
        return sign * np.asarray(obs["expert_action"], dtype=np.float64)[None] + rng.normal(0.0, 0.05, (n, 7))


def test_instruction_swap_is_one_for_a_policy_that_ignores_words(tmp_path):
    root = _dataset(tmp_path / "d", instructions=["put it there", "put it here", "put it there"])
    deaf = analyze(RecordedExpertNoise(0.2), [root], tmp_path / "a", n=4, stride=3, progress=False,
                   instruction_swap=True)["instruction_swap"]["pick_place"]
    assert deaf["instruction_gain"] == 1.0 and deaf["ticks"] == 3 * 4  # paired draws: exactly equal gaps
    assert deaf["instruction_gain_first_tick"] == 1.0
    told = analyze(_Listener(root), [root], tmp_path / "b", n=4, stride=3, progress=False,
                   instruction_swap=True)["instruction_swap"]["pick_place"]
    assert told["instruction_gain"] > 3 and told["gap_own"] < 0.15 and told["instruction_gain_first_tick"] > 3
    with pytest.raises(ValueError, match="different instructions"):
        analyze(RecordedExpertNoise(0.1), [_dataset(tmp_path / "same")], tmp_path / "c", n=2, progress=False,
                instruction_swap=True)
