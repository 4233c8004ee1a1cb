"""The evaluation's pure parts: the K rule, cells, the oracle / consensus scorers through rover_select, ranking
statistics, the summary rows and Wilson bounds, the report's tables and plots."""

import json

import numpy as np
import pytest

from rover_drake.eval.report import (PAIRED_KEYS, SUMMARY_KEYS, markdown_tables, paired_summary, summarize,
                                     write_report)
from rover_drake.eval.runner import EvalConfig, episode_keys, k_to_nm, parse_cells, video_seed_candidates
from rover_drake.stats import paired_difference_interval, rankdata, sign_test, spearman, wilson_interval
from rover_drake.verifiers.reference import ConsensusScorer, OracleScorer, pose_distance
from rover_drake.tasks import task_conditions
from rover_drake.tts import TtsConfig, rover_select


def test_k_maps_to_n_and_m_at_one_to_three():
    assert k_to_nm(32) == (8, 24)  # the default budget
    assert [k_to_nm(k) for k in (8, 16, 64)] == [(2, 6), (4, 12), (16, 48)]
    for bad in (0, 2, 30, 7.5):
        with pytest.raises(ValueError, match="multiple of 4"):
            k_to_nm(bad)
    assert EvalConfig(K=(8, 32), policy="scripted").budgets == [(2, 6), (8, 24)]
    assert EvalConfig(N=3, M=5, policy="scripted").budgets == [(3, 5)]


def test_cells_default_to_the_seven_task_conditions():
    assert len(parse_cells(())) == 7 == len(task_conditions())
    assert parse_cells(["pick_place"]) == ("pick_place/seen", "pick_place/unseen_object", "pick_place/unseen_position")
    assert parse_cells(["push_button/unseen_position", "push_button/unseen_position"]) == ("push_button/unseen_position",)
    with pytest.raises(ValueError, match="task 'push_button' has no condition 'unseen_object'; it has seen, "
                                         "unseen_position"):
        parse_cells(["push_button/unseen_object"])  # not a condition of that task
    with pytest.raises(ValueError, match="unknown task 'fly'; expected one of pick_place, push_button, stack_bowls"):
        parse_cells(["fly"])
    with pytest.raises(ValueError, match="method"):
        EvalConfig(methods=("greedy",), policy="scripted")
    with pytest.raises(ValueError, match="range"):
        EvalConfig(seeds="test", policy="scripted")


def test_episode_keys_share_seeds_and_run_base_once_per_scene():
    cfg = EvalConfig(tasks=("pick_place/seen",), K=(8, 16), episodes=2, methods=("base", "oracle"), policy="scripted")
    keys = episode_keys(cfg)
    assert ("pick_place", "seen", "base", 1, 0, 100000) in keys and ("pick_place", "seen", "oracle", 2, 6, 100001) in keys
    assert len(keys) == 2 * (1 + 2)
    assert {k[-1] for k in keys} == {100000, 100001}  # the eval range


class _FixedExpert:
    def __init__(self, action):
        self.action = np.asarray(action, dtype=np.float64)

    def expert_action(self, scene, obs):
        return self.action


def _oracle_and_candidates(seed: int, k: int):
    """(rng, a random expert action, the oracle's score function for it, k random candidates)."""
    rng = np.random.default_rng(seed)
    expert = np.r_[rng.uniform(-0.5, 0.5, 6), 1.0]
    oracle = OracleScorer(_FixedExpert(expert))
    cache = oracle.pre_encode({"privileged": {"scene": object()}})
    return rng, expert, lambda c: oracle.score(cache, c), np.c_[rng.uniform(-1, 1, (k, 6)), np.ones(k)]


def test_oracle_scores_pick_the_candidate_nearest_to_the_expert():
    rng, expert, score, cands = _oracle_and_candidates(0, 40)
    rewards, dirs = score(cands)
    assert int(np.argmax(rewards)) == int(np.argmin(np.linalg.norm(cands[:, :6] - expert[:6], axis=1)))
    assert dirs.shape == (40, 6)
    # through Algorithm 1's code path: N proposals + M Gaussian expansions, the nearest one executes
    props = np.c_[expert[:6] + rng.normal(0, 0.3, (4, 6)), np.ones(4)]
    res = rover_select(props, score, TtsConfig(4, 12, mode="random"), rng)
    d = pose_distance(res.candidates, expert)
    assert len(res.candidates) == 16 and res.chosen == int(np.argmin(d))
    with pytest.raises(ValueError, match="privileged"):
        OracleScorer(_FixedExpert(expert)).pre_encode({})


def test_oracle_directions_point_at_the_expert_and_guide_the_cone():
    rng, expert, score, cands = _oracle_and_candidates(2, 20)
    cands[3, :6] = expert[:6]  # one candidate already at the expert
    _, dirs = score(cands)
    way = expert[:6] - cands[:, :6]
    far = np.arange(20) != 3
    np.testing.assert_allclose(np.linalg.norm(dirs[far], axis=1), 1.0)
    np.testing.assert_allclose(np.sum(dirs[far] * way[far], axis=1), np.linalg.norm(way[far], axis=1))
    np.testing.assert_array_equal(dirs[3], np.zeros(6))
    # RoVer-DG with these directions: the cone expansions step toward the expert, Gaussian ones mostly do not
    props = np.c_[expert[:6] + 0.5 * rng.standard_normal((8, 6)) / np.sqrt(6), np.ones(8)]
    closer = {}
    for mode in ("dg", "random"):
        res = rover_select(props, score, TtsConfig(8, 240, mode=mode), rng)
        d = pose_distance(res.candidates, expert)
        exp = np.arange(len(d)) >= 8
        closer[mode] = float(np.mean(d[exp] < d[:8][res.parents[exp]]))
    assert closer["dg"] > 0.95 and closer["random"] < 0.5


def test_consensus_picks_the_candidate_nearest_to_the_proposal_mean():
    rng = np.random.default_rng(1)
    props = np.c_[rng.normal(0, 0.4, (4, 6)), -np.ones(4)]
    res = rover_select(props, lambda c: ConsensusScorer(4).score(None, c), TtsConfig(4, 12, mode="random"), rng)
    mean = res.candidates[:4, :6].mean(axis=0)  # the proposals come first (clipped as scored)
    assert res.chosen == int(np.argmin(np.linalg.norm(res.candidates[:, :6] - mean, axis=1)))


def test_sign_test_two_sided():
    assert sign_test(0, 0) == 1.0
    assert sign_test(3, 3) == 1.0  # an even split is as likely as it gets
    assert sign_test(5, 0) == pytest.approx(2 / 32)  # two tails of 1/32
    assert sign_test(56, 12) == sign_test(12, 56) == pytest.approx(6.2e-8, rel=0.02)
    assert sign_test(27, 21) == pytest.approx(0.47, abs=0.01)
    with pytest.raises(ValueError, match="integers >= 0"):
        sign_test(-1, 3)


def test_paired_difference_interval_covers_and_narrows_with_agreement():
    # the estimate is inside, and the bounds are rates of a difference
    lo, hi = paired_difference_interval(236, 19, 26, 69)
    assert lo < (19 - 26) / 350 < hi and -1.0 <= lo and hi <= 1.0
    # close to the Wald interval of the paired difference at this size (about 1.9 points of standard error)
    se = ((19 + 26) - (19 - 26) ** 2 / 350) ** 0.5 / 350
    assert lo == pytest.approx(-7 / 350 - 1.96 * se, abs=0.004) and hi == pytest.approx(-7 / 350 + 1.96 * se, abs=0.004)
    # the same two rates (30 of 50 each side, 8 scenes differing) are far better known on the same scenes than
    # when the methods disagree on every scene they can
    agree = paired_difference_interval(26, 4, 4, 16)
    disagree = paired_difference_interval(10, 20, 20, 0)
    assert agree[1] - agree[0] < 0.6 * (disagree[1] - disagree[0])
    assert paired_difference_interval(0, 0, 0, 0) == (-1.0, 1.0)
    assert paired_difference_interval(0, 30, 0, 0)[1] == 1.0  # never beyond a rate
    with pytest.raises(ValueError, match="integers >= 0"):
        paired_difference_interval(3, -1, 2, 4)
    # its coverage: paired outcomes drawn with known rates (0.7 and 0.6, correlated); the 95% interval holds the
    # true difference in about 95% of 2 000 samples of 100 scenes
    rng = np.random.default_rng(0)
    probs = np.array([0.55, 0.15, 0.05, 0.25])  # both, a only, b only, neither: rates 0.70 and 0.60
    hits = 0
    for counts in rng.multinomial(100, probs, size=2000):
        lo, hi = paired_difference_interval(*counts)
        hits += lo <= 0.1 <= hi
    assert 0.93 <= hits / 2000 <= 0.975


def test_paired_summary_pairs_scenes_per_budget():
    rows = []
    for s in range(6):
        rows.append(_row("pick_place", "seen", "base", s, s < 2))
        for n, m in ((2, 6), (8, 24)):
            rows.append(_row("pick_place", "seen", "rover_dg", s, s < 4 if n == 8 else s < 3, n, m))
            rows.append(_row("pick_place", "seen", "rover_random", s, s in (0, 5), n, m))
    rows.append(_row("pick_place", "seen", "rover_dg", 9, True))  # a scene no other method ran: not paired
    paired = paired_summary(rows)
    assert all(tuple(e) == PAIRED_KEYS for e in paired)
    by = {(e["K"], e["a"], e["b"]): e for e in paired}
    assert set(by) == {(k, a, b) for k in (8, 32) for a, b in
                       (("rover_dg", "base"), ("rover_dg", "rover_random"), ("rover_random", "base"))}
    e = by[(32, "rover_dg", "rover_random")]  # dg solves 0-3, random 0 and 5
    assert (e["scenes"], e["a_successes"], e["b_successes"], e["won"], e["lost"]) == (6, 4, 2, 3, 1)
    assert e["difference"] == pytest.approx(2 / 6) and e["p_sign_test"] == pytest.approx(sign_test(3, 1))
    assert (e["diff_low"], e["diff_high"]) == pytest.approx(paired_difference_interval(1, 3, 1, 1))
    assert by[(8, "rover_dg", "base")]["won"] == 1 and by[(8, "rover_dg", "base")]["lost"] == 0  # base at K = 1


def test_spearman_and_ranks():
    assert list(rankdata([3.0, 1.0, 2.0, 2.0])) == [3.0, 0.0, 1.5, 1.5]
    x = np.arange(10.0)
    assert spearman(x, x ** 3) == pytest.approx(1.0)
    assert spearman(x, -x) == pytest.approx(-1.0)
    assert np.isnan(spearman(x, np.ones(10)))


def _row(task, cond, method, seed, success, n=8, m=24, ranking=None):
    r = {"task": task, "condition": cond, "method": method, "policy": "scripted", "N": 1 if method == "base" else n,
         "M": 0 if method == "base" else m, "seed": seed, "success": success, "steps": 10, "tick_ms": {"total": 5.0},
         "counters": {}}
    if ranking:
        r["ranking"] = ranking
    return r


def test_summary_rows_and_wilson_bounds():
    lo, hi = wilson_interval(7, 10)
    assert lo < 0.7 < hi and (round(lo, 3), round(hi, 3)) == (0.397, 0.892)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0) and wilson_interval(0, 10)[0] == 0.0
    rows = [_row("pick_place", "seen", "base", s, s % 2 == 0) for s in range(4)]
    rows += [_row("pick_place", "seen", "rover_dg", s, True) for s in range(4)]
    summary = summarize(rows)
    assert [tuple(s) for s in summary] == [SUMMARY_KEYS] * 2
    base = next(s for s in summary if s["method"] == "base")
    assert (base["N"], base["M"], base["episodes"], base["successes"], base["success_rate"]) == (1, 0, 4, 2, 0.5)
    assert (base["ci_low"], base["ci_high"]) == pytest.approx(wilson_interval(2, 4))


def test_report_has_the_avg_row_paper_layout_and_plots(tmp_path, saved_figures):
    rank = {"ticks": 10, "top1_oracle": 0.3, "spearman": 0.4, "chosen_dist": 0.2, "oracle_dist": 0.1,
            "first_dist": 0.3}
    rows = []
    for cell in (("pick_place", "seen"), ("stack_bowls", "unseen_position")):
        for s in range(3):
            rows.append(_row(*cell, "base", s, s == 0))
            for n, m in ((2, 6), (8, 24)):
                rows.append(_row(*cell, "rover_dg", s, s < 2, n, m, rank))
                rows.append(_row(*cell, "rover_random", s, s < 1, n, m, rank))
                rows.append(_row(*cell, "oracle", s, True, n, m))
    table = markdown_tables(summarize(rows))
    assert table.count("| **Avg.** |") == 2  # one per budget
    assert "## K = 32 (N = 8, M = 24" in table and "## K = 8 (N = 2, M = 6" in table
    avg = next(line for line in table.splitlines() if line.startswith("| **Avg.**"))
    assert "33.3% [" in avg and "(2/6)" in avg  # base: 1/3 in each cell
    assert "| Method | pick_place seen | stack_bowls unseen_position | Avg. |" in table
    assert "| RoVer DG | 67% | 67% | 66.7% |" in table
    write_report(rows, tmp_path)
    for name in ("success.png", "success_vs_k.png", "ranking.png"):
        assert (tmp_path / name).stat().st_size > 1000, name
    # the plots show the rows' numbers: per cell at K = 32, base 1/3, RoVer DG 2/3, RoVer random 1/3, oracle 3/3
    from matplotlib.container import BarContainer, ErrorbarContainer

    def bars(ax):
        return {c.get_label(): [round(p.get_height(), 6) for p in c] for c in ax.containers
                if isinstance(c, BarContainer)}

    third, two_thirds = round(100 / 3, 6), round(200 / 3, 6)
    assert bars(saved_figures["success.png"].axes[0]) == {
        "base": [third] * 2, "RoVer DG": [two_thirds] * 2, "RoVer random": [third] * 2, "oracle": [100.0] * 2}
    vs_k = saved_figures["success_vs_k.png"].axes[0]
    lines = {c.get_label(): (list(c.lines[0].get_xdata()), [round(y, 6) for y in c.lines[0].get_ydata()])
             for c in vs_k.containers if isinstance(c, ErrorbarContainer)}
    assert lines == {"RoVer DG": ([8, 32], [two_thirds] * 2), "oracle": ([8, 32], [100.0] * 2),
                     "RoVer random": ([8, 32], [third] * 2)}
    base_line = next(ln for ln in vs_k.lines if ln.get_label() == "base (K = 1)")
    assert round(base_line.get_ydata()[0], 6) == third
    top1, rho = saved_figures["ranking.png"].axes
    assert bars(top1) == {"RoVer DG": [0.3] * 2, "RoVer random": [0.3] * 2}
    assert bars(rho) == {"RoVer DG": [0.4] * 2, "RoVer random": [0.4] * 2}
    assert next(ln for ln in top1.lines if ln.get_label() == "chance 1/K").get_ydata()[0] == 1 / 32
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert isinstance(summary, list) and len(summary) == 2 * (1 + 3 * 2)
    ranking = json.loads((tmp_path / "ranking.json").read_text())
    assert {r["method"] for r in ranking} == {"rover_dg", "rover_random"}
    report = (tmp_path / "report.md").read_text()
    assert "Avg." in report
    paired = json.loads((tmp_path / "paired.json").read_text())
    assert paired == paired_summary(rows)
    # per cell at K = 32 RoVer DG solves seeds 0-1 and RoVer random seed 0: over both cells 2 won, 0 lost
    assert "| 32 | RoVer DG | RoVer random | 6 | 2 / 0 | +33.3 [" in report
    one = tmp_path / "one"
    one.mkdir()
    write_report([r for r in rows if r["N"] + r["M"] in (1, 32)], one)
    assert (one / "success.png").is_file() and not (one / "success_vs_k.png").exists()  # one budget: no K plot


def test_video_seed_is_one_where_the_methods_differ():
    rows = [_row("pick_place", "seen", "base", 0, True), _row("pick_place", "seen", "rover_dg", 0, True),
            _row("pick_place", "seen", "base", 1, False), _row("pick_place", "seen", "rover_dg", 1, True),
            _row("pick_place", "seen", "rover_dg", 2, False, 2, 6), _row("pick_place", "seen", "base", 2, True)]
    assert video_seed_candidates(rows, (8, 24))[0] == ("pick_place", "seen", 1)
    assert video_seed_candidates(rows[:2], (8, 24)) == []


def test_an_old_config_is_read_under_the_renamed_keys():
    from rover_drake.eval.runner import upgrade_config

    old = {"prm": "models/checkpoints/prm_small", "N": 8, "resolved": {"prm": "x", "prm_sha256": "ab", "budgets": []}}
    new = upgrade_config(old)
    assert new == {"verifier": "models/checkpoints/prm_small", "N": 8,
                   "resolved": {"verifier": "x", "verifier_sha256": "ab", "budgets": []}}
    assert upgrade_config(new) == new and "prm" in old  # today's keys pass through; the input is not changed
    assert upgrade_config({"prm": None})["verifier"] == "prm"  # the old default, the shipped PRM
    assert upgrade_config({"verifier": None})["verifier"] is None
    assert "prm" not in EvalConfig.__dataclass_fields__ and "verifier" in EvalConfig.__dataclass_fields__
