"""Long evaluations: workers are replaced after a number of episodes, rows say which worker ran them and how much
memory it held, and the report counts the differential IK's saturated ticks."""

import json

from rover_drake.eval.report import summarize, write_report
from rover_drake.eval.runner import EvalConfig, evaluate


def _row(method, seed, ik, n=1, m=0):
    return {"task": "pick_place", "condition": "seen", "method": method, "policy": "scripted", "N": n, "M": m,
            "seed": seed, "success": seed % 2 == 0, "steps": 10, "tick_ms": {"total": 5.0}, "counters": {},
            "ik_stuck_ticks": ik}


def test_report_counts_ik_stuck_ticks(tmp_path):
    rows = [_row("base", s, ik) for s, ik in enumerate((0, 3, 0, 5))] + [_row("consensus", 0, 0, 8, 24)]
    summary = summarize(rows)
    base = next(s for s in summary if s["method"] == "base")
    assert (base["ik_stuck_ticks"], base["ik_stuck_episodes"]) == (8, 2)
    write_report(rows, tmp_path)
    report = (tmp_path / "report.md").read_text()
    assert "## Differential IK saturation" in report
    assert "| base | 4 | 8 | 2 |" in report and "| consensus | 1 | 0 | 0 |" in report
    assert json.loads((tmp_path / "summary.json").read_text())[0]["ik_stuck_ticks"] is not None


def test_rows_written_before_the_count_report_none(tmp_path):
    rows = [_row("base", s, 0) for s in range(2)]
    for r in rows:
        del r["ik_stuck_ticks"]
    assert summarize(rows)[0]["ik_stuck_ticks"] is None
    write_report(rows, tmp_path)
    assert "Differential IK" not in (tmp_path / "report.md").read_text()


def test_two_workers_are_replaced_after_each_batch(tmp_path):
    cfg = EvalConfig(tasks=("push_button/seen",), methods=("base",), episodes=4, policy="scripted", max_steps=1)
    rows = evaluate(cfg, tmp_path, workers=2, progress=False, episodes_per_worker=1)
    assert len(rows) == 4
    pid = {int(r["seed"]): r["worker_pid"] for r in rows}
    first, second = cfg.seed_list[:2], cfg.seed_list[2:]  # batches of workers x episodes_per_worker = 2
    assert not {pid[s] for s in first} & {pid[s] for s in second}  # fresh processes for the second batch
    assert all(r["worker_rss_mb"] > 0 and r["ik_stuck_ticks"] == 0 for r in rows)
