"""The evaluation end to end on the scripted policy and a tiny PRM, a few ticks per episode: every method writes
its row, a torn line is rerun, a changed setting is refused, a learned policy's loop carries the privileged
observation, videos are written."""

import json

import numpy as np
import pytest

from rover_drake.eval.runner import METHODS, EvalConfig, episode_keys, evaluate, load_results, row_key, write_videos
from rover_drake.cli import build_parser
from rover_drake.eval.runner import config_from_args

ROW_FIELDS = ("task", "condition", "method", "policy", "N", "M", "seed", "success", "steps", "tick_ms", "counters")


def _config(verifier, **kw):
    base = dict(tasks=("pick_place/seen",), K=(8,), episodes=1, policy="scripted", verifier=verifier, max_steps=3)
    base.update(kw)
    return EvalConfig(**base)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, tiny_prm_dir):
    out = tmp_path_factory.mktemp("eval")
    rows = evaluate(_config(tiny_prm_dir), out, workers=1, progress=False)
    return out, rows


def test_every_method_writes_a_row(run_dir, tiny_prm_dir):
    out, rows = run_dir
    assert sorted(r["method"] for r in rows) == sorted(METHODS)
    for r in rows:
        assert all(k in r for k in ROW_FIELDS), r
        assert r["steps"] == 3 and r["policy"] == "scripted" and r["seed"] == 100000
        assert (r["N"], r["M"]) == ((1, 0) if r["method"] == "base" else (2, 6))
    by = {r["method"]: r for r in rows}
    assert by["rover_dg"]["mode"] == "dg" and by["oracle"]["mode"] == by["consensus"]["mode"] == "random"
    assert by["rover_dg"]["ranking"]["ticks"] == 3 and "ranking" not in by["oracle"]
    assert by["oracle"]["verifier"].startswith("oracle") and by["base"]["verifier"] == "none"
    assert by["rover_dg"]["verifier"] == f"PRM checkpoint {tiny_prm_dir}" and "prm" not in by["rover_dg"]
    assert len(load_results(out / "results.jsonl")) == 5
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["resolved"]["budgets"] == [[2, 6]] and cfg["resolved"]["expansion_sigma"] == 0.1
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary) == 5 and "| **Avg.** |" in (out / "report.md").read_text()


def test_a_torn_line_is_rerun_and_a_changed_setting_refused(run_dir, tiny_prm_dir):
    out, rows = run_dir
    path = out / "results.jsonl"
    lines = path.read_text().splitlines()
    torn = json.loads(lines[-1])
    path.write_text("\n".join(lines[:-1]) + "\n" + lines[-1][: len(lines[-1]) // 2])  # a killed write
    again = evaluate(_config(tiny_prm_dir), out, workers=1, progress=False)
    assert sorted(map(row_key, again)) == sorted(map(row_key, rows))
    rerun = next(r for r in again if row_key(r) == row_key(torn))
    assert rerun["success"] == torn["success"] and rerun["steps"] == torn["steps"]
    assert len(load_results(path)) == 5  # the torn half line is skipped, the rerun appended on its own line
    # nothing left to do: no episode runs, the report is rewritten
    assert len(evaluate(_config(tiny_prm_dir), out, workers=1, progress=False)) == 5
    with pytest.raises(ValueError, match="pose_noise"):
        evaluate(_config(tiny_prm_dir, pose_noise=0.5), out, progress=False)
    with pytest.raises(ValueError, match="chunk_score_steps"):
        evaluate(_config(tiny_prm_dir, chunk_score_steps=2), out, progress=False)
    # a folder written before chunk scoring existed ran first-action scores: it resumes under the default; one
    # from before the DP's U-Net form was recorded resumes too (a scripted run records False, as such folders imply)
    cfg_path = out / "config.json"
    old = json.loads(cfg_path.read_text())
    assert old["dp_time_major"] is False
    del old["chunk_score_steps"], old["dp_time_major"]
    cfg_path.write_text(json.dumps(old))
    assert len(evaluate(_config(tiny_prm_dir), out, workers=1, progress=False)) == 5


def test_a_prm_replaced_under_the_same_path_is_refused_for_prm_methods_only(tmp_path, tiny_prm_dir):
    """The PRM's weights hash is kept: rover_* rows of two PRMs sharing a folder never mix; oracle and consensus,
    which only read its sigma_base, may go on."""
    import shutil

    import torch

    from rover_drake.verifiers.prm.modeling_prm import RoVerPrm

    prm = tmp_path / "prm"
    shutil.copytree(tiny_prm_dir, prm)
    out = tmp_path / "eval"
    evaluate(_config(str(prm), methods=("base", "rover_dg")), out, workers=1, progress=False)
    sha = json.loads((out / "config.json").read_text())["resolved"]["verifier_sha256"]
    assert isinstance(sha, str) and len(sha) == 64
    model = RoVerPrm.from_pretrained(prm, device="cpu")
    with torch.no_grad():
        model.reward_query.add_(1.0)
    model.save_pretrained(prm)
    with pytest.raises(ValueError, match="verifier_sha256"):
        evaluate(_config(str(prm), methods=("base", "rover_dg")), out, workers=1, progress=False)
    rows = evaluate(_config(str(prm), methods=("base", "oracle")), out, workers=1, progress=False)
    assert sorted(r["method"] for r in rows) == ["base", "oracle"]


def test_an_old_folder_that_says_prm_resumes_under_verifier(tmp_path, tiny_prm_dir):
    """Folders written before the rename keep "prm" in config.json (and resolved "prm", "prm_sha256"): read under
    the new names, the same setting resumes (nothing reruns), and another verifier is still refused."""
    out = tmp_path / "eval"
    rows = evaluate(_config(tiny_prm_dir, methods=("base", "rover_dg")), out, workers=1, progress=False)
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["verifier"] == tiny_prm_dir and "prm" not in cfg and "prm_sha256" not in cfg["resolved"]
    old = {("prm" if k == "verifier" else k): v for k, v in cfg.items()}
    old["resolved"] = {{"verifier": "prm", "verifier_sha256": "prm_sha256"}.get(k, k): v
                       for k, v in cfg["resolved"].items()}
    (out / "config.json").write_text(json.dumps(old))
    (out / "results.jsonl").write_text("".join(json.dumps({("prm" if k == "verifier" else k): v for k, v in r.items()})
                                               + "\n" for r in rows))
    lines = (out / "results.jsonl").read_text()
    assert '"prm": "none"' in lines and '"verifier"' not in lines
    again = evaluate(_config(tiny_prm_dir, methods=("base", "rover_dg")), out, workers=1, progress=False)
    assert sorted(map(row_key, again)) == sorted(map(row_key, rows))
    assert (out / "results.jsonl").read_text() == lines  # nothing reran
    assert {r["method"]: r["verifier"] for r in again} == {"base": "none", "rover_dg": f"PRM checkpoint {tiny_prm_dir}"}
    (out / "config.json").write_text(json.dumps({**old, "prm": "models/checkpoints/other"}))
    with pytest.raises(ValueError, match=r"\['verifier'\] differ"):
        evaluate(_config(tiny_prm_dir, methods=("base", "rover_dg")), out, workers=1, progress=False)


def test_an_old_folder_of_the_old_default_resumes_with_the_shipped_prm_named(tmp_path):
    """`"prm": null` ran the shipped PRM (then the default): it resumes under `verifier="prm"`, and is refused
    under today's default (the locator verifier)."""
    out = tmp_path / "eval"
    cfg = dict(tasks=("pick_place/seen",), methods=("base",), episodes=1, policy="scripted", max_steps=2)
    evaluate(EvalConfig(**cfg, verifier="prm"), out, workers=1, progress=False)
    written = json.loads((out / "config.json").read_text())
    old = {("prm" if k == "verifier" else k): (None if k == "verifier" else v) for k, v in written.items()}
    (out / "config.json").write_text(json.dumps(old))
    assert len(evaluate(EvalConfig(**cfg, verifier="prm"), out, workers=1, progress=False)) == 1
    (out / "config.json").write_text(json.dumps(old))
    with pytest.raises(ValueError, match=r"\['verifier'\] differ"):
        evaluate(EvalConfig(**cfg), out, workers=1, progress=False)


def test_cli_builds_the_config():
    args = build_parser().parse_args(["eval", "--tasks", "push_button", "stack_bowls/seen", "--K", "8", "32",
                                      "--methods", "base", "oracle", "--seeds", "val", "--episodes", "3",
                                      "--policy", "scripted", "--out", "x"])
    cfg = config_from_args(args)
    assert cfg.tasks == ("push_button/seen", "push_button/unseen_position", "stack_bowls/seen")
    assert cfg.budgets == [(2, 6), (8, 24)] and cfg.seed_list == [50000, 50001, 50002]
    assert len(config_from_args(build_parser().parse_args(["eval", "--policy", "scripted", "--out", "x"])).tasks) == 7
    cs = config_from_args(build_parser().parse_args(["eval", "--policy", "scripted", "--chunk-score-steps", "4",
                                                     "--out", "x"]))
    from rover_drake.eval.runner import loop_settings
    from rover_drake.rollout.settings import tts_config

    assert cs.chunk_score_steps == 4 and cfg.chunk_score_steps == 1
    rover = loop_settings(cs, "rover_dg", "pick_place", "seen", 8, 24, 0.1)
    assert tts_config(rover).chunk_score_steps == 4
    head = config_from_args(build_parser().parse_args(["eval", "--policy", "scripted", "--prm-score", "head",
                                                       "--out", "x"]))
    assert head.prm_score == "head" and cfg.prm_score is None
    assert loop_settings(head, "rover_dg", "pick_place", "seen", 8, 24, 0.1).prm_score == "head"
    assert loop_settings(head, "oracle", "pick_place", "seen", 8, 24, 0.1).prm_score is None
    with pytest.raises(ValueError, match="chunk_score_steps"):
        config_from_args(build_parser().parse_args(["eval", "--policy", "scripted", "--chunk-score-steps", "0",
                                                    "--out", "x"]))


class _Learned:
    """A stand-in learned policy: no `expert`, zero actions."""

    frame = "world"
    chunk_length = 1

    def predict_action(self, obs, n, rng):
        return np.zeros((n, 7))


def test_a_learned_policy_loop_carries_the_privileged_observation():
    from rover_drake.rollout.settings import LoopSettings, make_loop

    plain, _ = make_loop(LoopSettings(policy="scripted", rover=False), scene_seed=1, policy=_Learned())
    priv, _ = make_loop(LoopSettings(policy="scripted", rover=False, privileged=True), scene_seed=1,
                        policy=_Learned())
    assert plain.privileged_system is None and priv.privileged_system is not None
    obs = priv.diagram.GetOutputPort("observation").Eval(priv.create_context(1))
    assert obs["privileged"]["scene"] is priv.scene


def test_videos_rerun_a_differing_seed_per_method(tmp_path, tiny_prm_dir, video_check):
    cfg = _config(tiny_prm_dir, methods=("base", "oracle"), max_steps=2)
    rows = [{"task": "pick_place", "condition": "seen", "method": "base", "N": 1, "M": 0, "seed": 100000,
             "success": False},
            {"task": "pick_place", "condition": "seen", "method": "oracle", "N": 2, "M": 6, "seed": 100000,
             "success": True}]
    info = write_videos(cfg, rows, tmp_path, sigma=0.1)
    assert info["seed"] == 100000 and set(info["videos"]) == {"base", "oracle"}
    for m in ("base", "oracle"):
        video_check(tmp_path / f"video_{m}.mp4", "pick_place", "seen", 100000, ticks=2)
    assert json.loads((tmp_path / "videos.json").read_text())["task"] == "pick_place"


def test_videos_pass_over_a_seed_whose_rerun_flips_a_row(tmp_path, tiny_prm_dir):
    """Seed 100000's oracle row says success, which a 2-tick rerun cannot reproduce: it is passed over for
    100001, where the outcomes differ in a method not rerun here and base and oracle reproduce their rows."""
    cfg = _config(tiny_prm_dir, methods=("base", "oracle"), max_steps=2)

    def row(method, seed, ok):
        n, m = (1, 0) if method == "base" else (2, 6)
        return {"task": "pick_place", "condition": "seen", "method": method, "N": n, "M": m, "seed": seed,
                "success": ok}

    rows = [row("base", 100000, False), row("oracle", 100000, True),
            row("base", 100001, False), row("oracle", 100001, False), row("consensus", 100001, True)]
    info = write_videos(cfg, rows, tmp_path, sigma=0.1)
    assert info["seed"] == 100001 and "note" not in info
    assert info["passed_over"] == [{"task": "pick_place", "condition": "seen", "seed": 100000,
                                    "flipped_on_rerun": ["oracle"]}]
    assert all(v["reproduces_row"] for v in info["videos"].values())
    assert write_videos(cfg, rows, tmp_path / "one", sigma=0.1, tries=1)["seed"] == 100000


def test_the_prm_score_form_reaches_the_loaded_prm(tiny_prm_dir):
    from rover_drake.rollout.settings import LoopSettings, make_verifier

    prm, _ = make_verifier(LoopSettings(policy="scripted", verifier=str(tiny_prm_dir), prm_score="head"))
    assert prm.score_form == "head"
    assert make_verifier(LoopSettings(policy="scripted", verifier=str(tiny_prm_dir)))[0].score_form is None


def test_the_diffusion_policy_is_named_by_its_weights_not_its_path(tmp_path):
    """A results folder resumes with the same DP weights under another path (a clone elsewhere) and refuses other
    weights under any path; a folder written before the hash was kept still compares the path."""
    import shutil

    first = tmp_path / "dp_a"
    first.mkdir()
    (first / "config.json").write_text("{}")
    (first / "model.safetensors").write_bytes(b"weights one")
    same = tmp_path / "elsewhere" / "dp"
    shutil.copytree(first, same)
    cfg = dict(tasks=("pick_place/seen",), methods=("base",), episodes=1, policy="dp")
    out = tmp_path / "eval"
    out.mkdir()
    row = {"task": "pick_place", "condition": "seen", "method": "base", "policy": "dp", "N": 1, "M": 0,
           "seed": 100000, "success": True, "steps": 5}
    (out / "results.jsonl").write_text(json.dumps(row) + "\n")  # the one episode is done: nothing runs
    assert len(evaluate(EvalConfig(**cfg, policy_checkpoint=str(first)), out, progress=False)) == 1
    sha = json.loads((out / "config.json").read_text())["resolved"]["policy_sha256"]
    assert isinstance(sha, str) and len(sha) == 64
    assert len(evaluate(EvalConfig(**cfg, policy_checkpoint=str(same)), out, progress=False)) == 1
    (same / "model.safetensors").write_bytes(b"weights two")
    with pytest.raises(ValueError, match="policy_sha256"):
        evaluate(EvalConfig(**cfg, policy_checkpoint=str(same)), out, progress=False)
    old = json.loads((out / "config.json").read_text())
    del old["resolved"]["policy_sha256"]
    (out / "config.json").write_text(json.dumps(old))
    with pytest.raises(ValueError, match="policy_checkpoint"):
        evaluate(EvalConfig(**cfg, policy_checkpoint=str(first)), out, progress=False)


def test_the_consensus_prior_reaches_the_prm_methods_only(tiny_prm_dir, tmp_path):
    from rover_drake.eval.runner import _scorer, loop_settings
    from rover_drake.verifiers.consensus_prior import ConsensusPrior

    cfg = config_from_args(build_parser().parse_args(["eval", "--policy", "scripted", "--consensus-prior", "1.5",
                                                      "--prm", str(tiny_prm_dir), "--out", "x"]))
    assert cfg.consensus_prior == 1.5
    assert loop_settings(cfg, "rover_dg", "pick_place", "seen", 8, 24, 0.1).consensus_prior == 1.5
    assert loop_settings(cfg, "consensus", "pick_place", "seen", 8, 24, 0.1).consensus_prior == 0.0
    prm, note = _scorer(cfg, "rover_random", "pick_place", 8)
    assert isinstance(prm, ConsensusPrior) and prm.weight == 1.5 and "consensus prior of weight 1.5" in note
    plain, _ = _scorer(_config(tiny_prm_dir), "rover_dg", "pick_place", 8)
    assert not isinstance(plain, ConsensusPrior)
    with pytest.raises(ValueError, match="consensus_prior"):
        _config(tiny_prm_dir, consensus_prior=-1.0)
    rows = evaluate(_config(tiny_prm_dir, methods=("rover_dg",), consensus_prior=1.0), tmp_path, progress=False)
    assert rows[0]["steps"] == 3 and rows[0]["ranking"]["ticks"] == 3 and "consensus prior" in rows[0]["verifier"]


def test_a_locator_verifier_scores_each_task_bound_to_it(tmp_path):
    """`--verifier` naming a locator verifier folder: the rover methods load it once per task (its head is conditioned
    on the task), and every selection tick is scored."""
    from rover_drake.paths import checkpoints_dir

    folder = str(checkpoints_dir() / "locator")
    cfg = _config(folder, tasks=("stack_bowls/seen", "push_button/seen"), methods=("rover_random", "rover_dg"))
    rows = evaluate(cfg, tmp_path, workers=1, progress=False)
    assert len(rows) == 4
    for r in rows:
        assert r["verifier"] == f"locator verifier {folder} ({r['task']})", r["verifier"]
        assert r["ranking"]["ticks"] == 3 and r["counters"]["prm_refused"] == 0
    assert json.loads((tmp_path / "config.json").read_text())["resolved"]["expansion_sigma"] == 0.1


def test_a_killed_evaluate_with_two_workers_resumes_without_rerunning_or_losing_an_episode(tmp_path, tiny_prm_dir):
    """`rover-drake eval --workers 2`, SIGKILLed (its whole process group, the workers too) once some rows are
    written, then resumed: every row written before the kill is kept as it was, no episode is run twice, and the
    episodes are those of an uninterrupted run."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "killed"
    episodes = 6
    cmd = [sys.executable, "-m", "rover_drake.cli", "eval", "--tasks", "push_button/seen", "--methods", "base",
           "rover_dg", "--K", "8", "--episodes", str(episodes), "--policy", "scripted", "--verifier", tiny_prm_dir,
           "--max-steps", "2", "--workers", "2", "--out", str(out)]
    config = EvalConfig(tasks=("push_button/seen",), methods=("base", "rover_dg"), K=(8,), episodes=episodes,
                        policy="scripted", verifier=tiny_prm_dir, max_steps=2)
    wanted = set(episode_keys(config))
    assert len(wanted) == 2 * episodes
    results = out / "results.jsonl"
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        deadline = time.time() + 240
        while not (results.is_file() and len(load_results(results)) >= 3):
            assert proc.poll() is None and time.time() < deadline, "evaluate died or never wrote 3 rows"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the parent and its worker processes, no cleanup
        proc.wait()
    before = results.read_bytes()
    kept = load_results(results)
    assert 3 <= len(kept) < len(wanted), "the kill must land mid-run"
    assert len({row_key(r) for r in kept}) == len(kept) <= len(wanted)
    whole = before[: before.rfind(b"\n") + 1]  # the rows written whole before the kill (a torn tail is rerun)

    rows = evaluate(config, out, workers=2, progress=False)
    after = results.read_bytes()
    assert after.startswith(whole)  # no finished row rewritten
    lines = load_results(results)
    keys = [row_key(r) for r in lines]
    assert len(keys) == len(set(keys)) == len(wanted) and set(keys) == wanted  # none run twice, none lost
    assert {row_key(r) for r in rows} == wanted and len(rows) == len(wanted)
    for r in kept:
        assert next(x for x in lines if row_key(x) == row_key(r)) == r
