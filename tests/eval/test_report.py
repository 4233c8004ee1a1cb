import json

import pytest

from rover_drake.eval.report import markdown_table, summarize, wilson_interval, write_report
from rover_drake.eval.runner import EvalConfig, episode_keys, load_results


def _row(method, cond, seed, success):
    return {"method": method, "task": "pick_place", "condition": cond, "seed": seed, "success": success, "steps": 10,
            "tick_ms": {"total": 5.0}}


def test_wilson_interval_brackets_the_rate():
    lo, hi = wilson_interval(7, 10)
    assert lo < 0.7 < hi
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(10, 10)
    assert hi == pytest.approx(1.0) and lo > 0.6


def test_summary_counts_per_condition_and_method(tmp_path):
    rows = [_row("base", "seen", s, s % 2 == 0) for s in range(4)] + [_row("rover_dg", "seen", s, True) for s in range(4)]
    summary = summarize(rows)
    assert summary["seen"]["base"]["successes"] == 2 and summary["seen"]["base"]["n"] == 4
    assert summary["seen"]["rover_dg"]["rate"] == 1.0
    table = markdown_table(summary)
    assert "50% (2/4)" in table and "100% (4/4)" in table
    write_report(rows, tmp_path)
    assert (tmp_path / "success.png").stat().st_size > 1000
    assert json.loads((tmp_path / "summary.json").read_text())["seen"]["rover_dg"]["n"] == 4


def test_torn_last_line_is_ignored(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps(_row("base", "seen", 0, True)) + "\n" + '{"method": "rover_dg", "ta')
    rows = load_results(path)
    assert len(rows) == 1 and rows[0]["seed"] == 0


def test_episode_keys_share_seeds_across_methods():
    keys = episode_keys(EvalConfig(conditions=("seen", "unseen_position"), episodes=2, seed=5))
    assert ("base", "seen", 5) in keys and ("rover_dg", "seen", 5) in keys
    assert ("rover_random", "unseen_position", 6) in keys
    assert len(keys) == 2 * 2 * 3


def test_bad_names_are_refused():
    with pytest.raises(ValueError, match="condition"):
        EvalConfig(conditions=("moon",))
    with pytest.raises(ValueError, match="method"):
        EvalConfig(methods=("greedy",))
