"""`rover-drake bench loop` on a few ticks of the real loop (scripted base, the shipped PRM): both runs, their
ratios, and the wall time per tick split into the selections' measured parts and the rest."""

import pytest

from rover_drake.bench.loop import bench_loop


def test_bench_loop_splits_each_tick_into_selection_and_the_rest():
    report = bench_loop(steps=4, warmup_steps=1, policy="scripted", threads=1)
    for name, run in (("rover", report["rover"]), ("base", report["base"])):
        assert run["steps"] == 4 and run["selection_ticks"] == 4, name  # the scripted policy selects every tick
        assert run["tick_ms"]["total"] > 0 and run["wall_ms_per_tick"] > 0, name
        assert run["selection_ms_per_tick"] == pytest.approx(run["tick_ms"]["total"]), name
        # the simulation runs outside the selections and costs real time
        assert run["outside_selection_ms_per_tick"] > 0, name
        assert run["selection_ms_per_tick"] + run["outside_selection_ms_per_tick"] == \
            pytest.approx(run["wall_ms_per_tick"]), name
    assert report["rover"]["tick_ms"]["score"] > 0 and report["base"]["tick_ms"]["score"] == 0
    assert report["target"]["real_time_factor_at_least"] == 1.0 and report["setting"]["policy"] == "scripted"
    assert report["ratio"]["wall_rover_over_base"] == pytest.approx(report["rover"]["wall_s"] / report["base"]["wall_s"])
    with pytest.raises(ValueError, match="steps"):
        bench_loop(steps=0)
