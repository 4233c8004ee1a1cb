"""`rover-drake bench loop` on a few ticks of the real loop (scripted base, the shipped PRM): both runs, their
ratios, and the wall time per tick split into the selections' measured parts and the rest, checked against what
the test measures itself: each run timed from outside, and a known delay planted in the policy, which runs inside
every selection."""

import time

import pytest

import rover_drake.rollout.episode as episode
from rover_drake.bench.loop import bench_loop
from rover_drake.policies.scripted import ScriptedNoisyPolicy

SLEEP_S = 0.03  # planted in every policy call: inside the selection, never outside it


def test_bench_loop_splits_each_tick_into_selection_and_the_rest(monkeypatch):
    runs = []  # per run_episode call: its wall time from outside, and the policy calls (seconds each) inside it
    run_episode, predict = episode.run_episode, ScriptedNoisyPolicy.predict_action

    def timed_run(*args, **kwargs):
        runs.append({"policy_s": []})
        t0 = time.perf_counter()
        summary = run_episode(*args, **kwargs)
        runs[-1]["outside_s"] = time.perf_counter() - t0
        return summary

    def slow_predict(self, *args, **kwargs):
        t0 = time.perf_counter()
        out = predict(self, *args, **kwargs)
        time.sleep(SLEEP_S)
        runs[-1]["policy_s"].append(time.perf_counter() - t0)
        return out

    monkeypatch.setattr(episode, "run_episode", timed_run)
    monkeypatch.setattr(ScriptedNoisyPolicy, "predict_action", slow_predict)
    report = bench_loop(steps=4, warmup_steps=1, policy="scripted", threads=1)
    assert len(runs) == 4  # rover warm-up, rover, base warm-up, base
    for name, run, seen in (("rover", report["rover"], runs[1]), ("base", report["base"], runs[3])):
        calls = len(seen["policy_s"])
        assert run["steps"] == 4 and run["selection_ticks"] == calls == 4, name  # one policy call per selection
        # the run's own wall time lies within the time measured around it, and holds the planted delays
        assert calls * SLEEP_S < run["wall_s"] <= seen["outside_s"], (name, run, seen)
        assert run["wall_ms_per_tick"] == pytest.approx(1e3 * run["wall_s"] / 4), name
        # the policy's share is the time its calls took, measured here, and it is counted inside the selections
        mean_policy_ms = 1e3 * sum(seen["policy_s"]) / calls
        assert mean_policy_ms <= run["tick_ms"]["policy"] < mean_policy_ms + 20, (name, run["tick_ms"], seen)
        assert run["selection_ms_per_tick"] >= run["tick_ms"]["policy"] * calls / 4, name
        # what is left outside the selections (the simulation, history renders, glue) costs real time but not the
        # planted delays
        assert 0 < run["outside_selection_ms_per_tick"], name
        assert 4 * run["outside_selection_ms_per_tick"] + 1e3 * sum(seen["policy_s"]) <= 1e3 * seen["outside_s"], name
    assert report["rover"]["tick_ms"]["score"] > 0 and report["base"]["tick_ms"]["score"] == 0
    assert report["target"]["real_time_factor_at_least"] == 1.0 and report["setting"]["policy"] == "scripted"
    # RoVer over base, against the same ratio timed from outside (the runs' set-up, common to both, aside)
    outside_ratio = runs[1]["outside_s"] / runs[3]["outside_s"]
    assert 0.67 < report["ratio"]["wall_rover_over_base"] / outside_ratio < 1.5, (report["ratio"], outside_ratio)
    with pytest.raises(ValueError, match="steps must be >= 1, got 0"):
        bench_loop(steps=0)
