"""`rover-drake bench sim` runs end to end on a short simulation and reports its figures."""

import json

import pytest

from rover_drake.bench import sim


def test_bench_sim_reports_both_runs(tmp_path):
    report = sim.bench_sim(sim_seconds=0.2, render_repeats=2, width=32, height=32)
    assert report["wall_s_per_sim_s"] > 0 and report["wall_s_per_sim_s_no_cameras"] > 0
    assert report["cameras_over_no_cameras"] == pytest.approx(
        report["wall_s_per_sim_s"] / report["wall_s_per_sim_s_no_cameras"])
    assert set(report["render_ms"]) == {"overhead", "wrist"} and all(v > 0 for v in report["render_ms"].values())
    assert report["setting"]["cameras"]["wrist"] == [32, 32]
    assert "render overhead (32x32)" in sim.format_report(report)
    with pytest.raises(ValueError, match="sim_seconds"):
        sim.bench_sim(sim_seconds=0.0)


def test_bench_sim_cli_writes_json(tmp_path):
    import argparse

    parser = argparse.ArgumentParser()
    sim.add_arguments(parser)
    out = tmp_path / "sim.json"
    args = parser.parse_args(["--json", str(out), "--sim-seconds", "0.1", "--render-repeats", "1",
                              "--width", "24", "--height", "24"])
    assert sim.run(args) == 0
    data = json.loads(out.read_text())
    assert {"wall_s_per_sim_s", "render_ms", "wall_s_per_sim_s_no_cameras", "cameras_over_no_cameras"} <= set(data)
