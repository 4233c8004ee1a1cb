"""`rover-drake collect` in the real station: atomic episodes, resume after an interruption, the reader."""

import json

import numpy as np
import pytest

import rover_drake.rollout.collect as collect_mod
from rover_drake.rollout.collect import collect
from rover_drake.data.format import TMP_PREFIX
from rover_drake.data.reader import EpisodeDataset

TASK, COND = "push_button", "seen"  # the shortest expert episodes (about 10 ticks)


def test_collect_interrupt_resume_and_read(tmp_path, monkeypatch):
    out = tmp_path / "demos"
    real_write = collect_mod.write_episode
    calls = []

    def write_then_die(root, index, meta, arrays):
        calls.append(index)
        if len(calls) == 2:
            raise KeyboardInterrupt  # killed while writing the second episode
        return real_write(root, index, meta, arrays)

    monkeypatch.setattr(collect_mod, "write_episode", write_then_die)
    with pytest.raises(KeyboardInterrupt):
        collect(TASK, COND, 3, out, seed=10, progress=False)
    assert sorted(p.name for p in out.iterdir()) == ["dataset.json", "episode_000000"]
    first = (out / "episode_000000" / "steps.npz").stat().st_mtime_ns
    # What a hard kill leaves behind: a temp folder holding a partial episode.
    (out / f"{TMP_PREFIX}000001_4242").mkdir()
    (out / f"{TMP_PREFIX}000001_4242" / "steps.npz").write_bytes(b"partial")

    monkeypatch.setattr(collect_mod, "write_episode", real_write)
    summary = collect(TASK, COND, 3, out, seed=10, progress=False)
    assert (summary.skipped, summary.attempted, summary.kept) == (1, 2, 2)
    assert sorted(p.name for p in out.iterdir()) == ["dataset.json", "episode_000000", "episode_000001",
                                                     "episode_000002"]
    assert (out / "episode_000000" / "steps.npz").stat().st_mtime_ns == first  # finished work is kept as is
    again = collect(TASK, COND, 3, out, seed=10, progress=False)
    assert (again.skipped, again.attempted) == (3, 0)

    ds = EpisodeDataset(out)
    assert len(ds) == 3
    for i, ep in enumerate(ds):
        m = ep.meta
        assert (m["task"], m["condition"], m["seed"], m["success"]) == (TASK, COND, 10 + i, True)
        assert m["image_size"] == [128, 128] and m["instruction"] == m["scene"]["instruction"]
        a = ep.arrays()
        T = m["steps"]
        assert a["overhead"].shape == (T, 128, 128, 3) and a["wrist"].shape == (T, 128, 128, 3)
        assert a["overhead"].std() > 5 and a["wrist"].std() > 5  # real pictures, not blanks
        assert np.all(np.abs(a["action"]) <= 1) and np.all(a["action"][:, 6] == 1.0)  # the expert presses closed
        np.testing.assert_allclose(a["time"], np.arange(T) * 0.1, atol=1e-9)
        # where every object is at each tick, in the scene's order: the panels are welded, so where they started
        start = np.array([o["position"] for o in m["scene"]["objects"]], np.float32)
        assert a["object_xyz"].shape == (T, len(start), 3) and a["object_yaw"].shape == (T, len(start))
        np.testing.assert_allclose(a["object_xyz"], np.broadcast_to(start, a["object_xyz"].shape), atol=1e-5)
        np.testing.assert_allclose(a["object_yaw"][0], [o["yaw"] for o in m["scene"]["objects"]], atol=1e-5)
    samples = list(ds.iter_steps())
    assert len(samples) == ds.num_steps
    assert {"overhead", "wrist", "state", "instruction", "time", "action", "episode", "step"} <= set(samples[0])

    # The same seed reproduces the recorded episode exactly.
    from rover_drake.rollout import run_expert_episode

    replay = run_expert_episode(TASK, COND, 11, record=True)
    np.testing.assert_array_equal(replay.record["state"], ds[1].arrays()["state"])
    np.testing.assert_array_equal(replay.record["wrist"], ds[1].arrays()["wrist"])

    with pytest.raises(ValueError, match="holds a different dataset.*seed: folder has 10, this run 11"):
        collect(TASK, COND, 3, out, seed=11, progress=False)


def test_failed_expert_episodes_are_recorded_not_kept(tmp_path, monkeypatch):
    from rover_drake.rollout.episode import run_expert_episode as real_run

    # A two-tick limit: the expert cannot finish, so the episode fails.
    monkeypatch.setattr("rover_drake.rollout.episode.run_expert_episode",
                        lambda *a, **k: real_run(*a, **{**k, "max_steps": 2}))
    s = collect(TASK, COND, 1, tmp_path / "a", seed=0, progress=False)
    assert (s.kept, s.successes) == (0, 0)
    rec = json.loads((tmp_path / "a" / "episode_000000.rejected.json").read_text())
    assert rec["success"] is False and rec["steps"] == 2
    assert len(EpisodeDataset(tmp_path / "a")) == 0
    s = collect(TASK, COND, 1, tmp_path / "b", seed=0, keep_failed=True, progress=False)
    assert s.kept == 1 and EpisodeDataset(tmp_path / "b")[0].meta["success"] is False
    assert len(EpisodeDataset(tmp_path / "b", only_successful=True)) == 0


def test_cli_parses_and_checks_names(tmp_path, capsys):
    from rover_drake.cli import main

    assert main(["collect", "--task", TASK, "--episodes", "1", "--out", str(tmp_path / "c"), "--quiet"]) == 0
    assert "kept 1" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["collect", "--task", "pick", "--episodes", "1", "--out", str(tmp_path / "d")])
    assert main(["collect", "--task", "push_button", "--condition", "unseen_object", "--episodes", "1",
                 "--out", str(tmp_path / "e")]) == 2
    assert "no condition 'unseen_object'" in capsys.readouterr().err


def test_a_killed_collect_leaves_whole_episodes_and_resumes(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "rover_drake.cli", "collect", "--task", TASK, "--episodes", "50", "--out", str(out),
           "--seed", "3", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while not (out / "episode_000000").exists():
            assert proc.poll() is None and time.time() < deadline, "collect died or never wrote an episode"
            time.sleep(0.05)
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # no cleanup handlers run: a hard kill mid-run
        proc.wait()
    ds = EpisodeDataset(out)  # every folder it can see is a whole episode
    n = len(ds)
    assert n >= 1 and n < 50
    for ep in ds:
        assert ep.arrays()["state"].shape == (ep.meta["steps"], 8)
    summary = collect(TASK, COND, n + 1, out, seed=3, progress=False)
    assert (summary.skipped, summary.attempted) == (n, 1)
    assert [e.index for e in EpisodeDataset(out)] == list(range(n + 1))
    assert not any(p.name.startswith(TMP_PREFIX) for p in out.iterdir())


def test_dart_collection_executes_noise_and_records_the_expert(tmp_path):
    """`action_noise` (DART): the noise is executed, the recorded action is the clean expert's at each visited state."""
    from rover_drake.rollout import run_expert_episode

    clean = run_expert_episode(TASK, COND, 12, record=True).record
    dart = run_expert_episode(TASK, COND, 12, record=True, action_noise=0.5).record
    # Tick 0 starts from the same state: the label is the clean expert's action, not the noisy one that ran.
    np.testing.assert_allclose(dart["action"][0], clean["action"][0], atol=1e-6)
    n = min(len(clean["state"]), len(dart["state"]))
    assert np.abs(dart["state"][1:n, :3] - clean["state"][1:n, :3]).max() > 1e-3  # the noise moved the arm
    assert np.all(np.abs(dart["action"]) <= 1)
    # roll and pitch are not perturbed, so their corrections stay as small as in clean demonstrations
    assert np.abs(dart["action"][:, 3:5]).max() < 0.05

    out = tmp_path / "dart"
    s = collect(TASK, COND, 1, out, seed=12, progress=False, action_noise=0.5)
    assert json.loads((out / "dataset.json").read_text())["action_noise"] == 0.5
    assert s.attempted == 1
    with pytest.raises(ValueError, match="action_noise: folder has 0.5, this run None"):
        collect(TASK, COND, 1, out, seed=12, progress=False)
    with pytest.raises(ValueError, match="action_noise must be a finite number >= 0"):
        collect(TASK, COND, 1, tmp_path / "bad", seed=0, progress=False, action_noise=-1.0)


def test_on_policy_collection_runs_the_policy_and_records_the_expert(tmp_path):
    """`policy_checkpoint` (DAgger-style): the DP's own first proposal runs, the expert's action is the label."""
    from rover_drake.checkpoints import weights_sha256
    from rover_drake.paths import checkpoints_dir
    from rover_drake.policies.diffusion import DiffusionPolicy
    from rover_drake.rollout import run_expert_episode
    from rover_drake.rollout.episode import run_episode, run_policy_episode
    from rover_drake.systems.loop import build_loop
    from rover_drake.tasks import get_task

    dp_folder = checkpoints_dir() / "dp"
    policy = DiffusionPolicy.from_pretrained(dp_folder)
    task, seed = get_task("push_button"), 600
    labelled = run_policy_episode(task, policy, "seen", seed, max_steps=12).record
    loop = build_loop(task, task.sample_scene(seed, "seen"), policy=policy, rover=False)
    executed = run_episode(loop, seed=seed, max_steps=12, record=True).record
    # the same states (the labels do not steer), other actions: the executed ones are the DP's
    np.testing.assert_array_equal(labelled["state"], executed["state"])
    assert np.abs(labelled["action"] - executed["action"]).max() > 0.05
    # tick 0 is the scene's initial state, where the label is the expert's own first action
    expert = run_expert_episode(task, "seen", seed, record=True, max_steps=1).record
    np.testing.assert_allclose(labelled["action"][0], expert["action"][0], atol=1e-6)

    out = tmp_path / "onp"
    s = collect("push_button", "seen", 1, out, seed=seed, progress=False, policy_checkpoint=dp_folder)
    header = json.loads((out / "dataset.json").read_text())
    assert header["executor"] == "policy" and header["policy_sha256"] == weights_sha256(dp_folder)
    assert s.kept == 1 and EpisodeDataset(out).on_policy
    with pytest.raises(ValueError, match="exclude each other"):
        collect("push_button", "seen", 1, tmp_path / "bad", progress=False, action_noise=0.5,
                policy_checkpoint=dp_folder)


def test_on_policy_folders_keep_failed_episodes_as_labelled(tmp_path):
    """A failed demonstration teaches nothing; a failed on-policy episode's expert labels are what the learner needs."""
    from rover_drake.data.writer import open_dataset, write_episode

    t = 4
    arrays = {"overhead": np.zeros((t, 8, 8, 3), np.uint8), "wrist": np.zeros((t, 8, 8, 3), np.uint8),
              "state": np.zeros((t, 8), np.float32), "action": np.zeros((t, 7), np.float32),
              "time": np.arange(t) * 0.1}
    kept = {}
    for name, extra in (("demos", {}), ("onp", {"executor": "policy"})):
        root = open_dataset(tmp_path / name, {"task": TASK, "condition": COND, "seed": 0, "image_size": [8, 8],
                                              **extra})
        for i, ok in enumerate((True, False)):
            write_episode(root, i, {"task": TASK, "condition": COND, "seed": i, "instruction": "x", "steps": t,
                                    "success": ok, "image_size": [8, 8]}, arrays)
        kept[name] = [e.index for e in EpisodeDataset(root).labelled()]
    assert kept == {"demos": [0], "onp": [0, 1]}


def test_direct_labels_reach_the_labeller_and_the_header(tmp_path, monkeypatch):
    """`direct_labels`: the expert's rise_first=False action is recorded (the rule itself: tests/tasks)."""
    import rover_drake.rollout.episode as episode_mod
    from rover_drake.paths import checkpoints_dir

    seen, real = [], episode_mod.run_episode

    def spy(loop, **kw):
        seen.append(kw["rise_first_labels"])
        return real(loop, **{**kw, "max_steps": 3})

    monkeypatch.setattr(episode_mod, "run_episode", spy)
    out = tmp_path / "onp_direct"
    collect("push_button", "seen", 1, out, seed=600, progress=False, policy_checkpoint=checkpoints_dir() / "dp",
            direct_labels=True)
    assert seen == [False]
    header = json.loads((out / "dataset.json").read_text())
    assert header["labels"] == "direct" and EpisodeDataset(out).on_policy
    with pytest.raises(ValueError, match="direct_labels needs policy_checkpoint"):
        collect("push_button", "seen", 1, tmp_path / "bad", progress=False, direct_labels=True)


def test_rover_collection_executes_rover_and_records_the_expert(tmp_path, monkeypatch):
    """`prm_checkpoint`: RoVer (the DP's proposals ranked by that PRM, K = 32) executes; the labels stay the expert's."""
    import rover_drake.rollout.episode as episode_mod
    from rover_drake.checkpoints import weights_sha256
    from rover_drake.paths import checkpoints_dir
    from rover_drake.rollout import run_expert_episode

    loops, real = [], episode_mod.run_episode

    def spy(loop, **kw):
        loops.append(loop)
        return real(loop, **{**kw, "max_steps": 3})

    monkeypatch.setattr(episode_mod, "run_episode", spy)
    dp, prm = checkpoints_dir() / "dp", checkpoints_dir() / "prm_small"
    out = tmp_path / "onr"
    s = collect("push_button", "seen", 1, out, seed=600, progress=False, policy_checkpoint=dp, prm_checkpoint=prm)
    (loop,) = loops
    assert loop.rover and (loop.config.num_proposals, loop.config.num_expansions, loop.config.mode) == (8, 24, "dg")
    header = json.loads((out / "dataset.json").read_text())
    assert header["executor"] == "rover" and header["prm_sha256"] == weights_sha256(prm)
    assert header["policy_sha256"] == weights_sha256(dp)
    data = EpisodeDataset(out)
    assert s.kept == 1 and data.on_policy and len(data.labelled()) == 1
    expert = run_expert_episode("push_button", "seen", 600, record=True, max_steps=1).record
    np.testing.assert_allclose(data[0].arrays()["action"][0], expert["action"][0], atol=1e-6)
    with pytest.raises(ValueError, match="prm_checkpoint needs policy_checkpoint"):
        collect("push_button", "seen", 1, tmp_path / "bad", progress=False, prm_checkpoint=prm)
