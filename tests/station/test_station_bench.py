"""`rover-drake bench sim` runs end to end on a short simulation and reports its figures."""

import json

import pytest

from rover_drake.bench import sim


def test_bench_sim_reports_both_runs(tmp_path, monkeypatch):
    """The figures against what the test measures itself: each timed run and the renders timed from outside, and
    the image pulls counted (every control tick with cameras, none without)."""
    import time

    outside, pulls = {}, []
    time_sim, time_renders, pull = sim._time_sim, sim._time_renders, sim.CirclingCameraPuller._pull_images

    def timed_sim(scenario, pulled, seconds):
        t0 = time.perf_counter()
        n = len(pulls)
        out = time_sim(scenario, pulled, seconds)
        outside[pulled] = (time.perf_counter() - t0, len(pulls) - n)
        return out

    def timed_renders(scenario, repeats):
        t0 = time.perf_counter()
        out = time_renders(scenario, repeats)
        outside["renders"] = time.perf_counter() - t0
        return out

    def counted_pull(self, context):
        pulls.append(context.get_time())
        return pull(self, context)

    monkeypatch.setattr(sim, "_time_sim", timed_sim)
    monkeypatch.setattr(sim, "_time_renders", timed_renders)
    monkeypatch.setattr(sim.CirclingCameraPuller, "_pull_images", counted_pull)
    report = sim.bench_sim(sim_seconds=0.2, render_repeats=2, width=32, height=32)
    # wall seconds per simulated second: the timed 0.2 s of each run lies inside the time measured around it
    assert 0 < report["wall_s_per_sim_s"] * 0.2 <= outside[True][0], (report, outside)
    assert 0 < report["wall_s_per_sim_s_no_cameras"] * 0.2 <= outside[False][0], (report, outside)
    assert report["cameras_over_no_cameras"] > 0
    # the camera run pulled the images at every 10 Hz tick of its 0.4 s (warm-up included), the other never
    assert outside[True][1] == 5 and outside[False][1] == 0, outside
    # per camera the median of 2 renders; at least half the samples reach it, all of them inside the timed call
    assert set(report["render_ms"]) == {"overhead", "wrist"} and all(v > 0 for v in report["render_ms"].values())
    assert sum(report["render_ms"].values()) * 1e-3 <= outside["renders"], (report["render_ms"], outside)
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
