"""A two-episode evaluation as Ray tasks on a local 2-CPU Ray that the test starts and stops: the rows equal a
local run's, and nothing is left behind (no Ray process, no ~/.ray, no /tmp/ray, the temp dir removed)."""

import os
import secrets
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from rover_drake.eval.runner import EvalConfig, evaluate, row_key  # noqa: E402

SAME = ("success", "failed", "steps", "sim_s", "counters", "N", "M", "seed", "method", "task", "condition")


def _procs_mentioning(text: str) -> list[str]:
    out = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
    return [line for line in out.splitlines()[1:] if text in line and "ps -eo" not in line]


def test_two_episodes_as_ray_tasks_match_local_and_leave_nothing(tmp_path, tiny_prm_dir, monkeypatch):
    home_ray, tmp_ray = Path.home() / ".ray", Path("/tmp/ray")
    had = {p: p.exists() for p in (home_ray, tmp_ray)}
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    cfg = EvalConfig(tasks=("push_button/seen",), methods=("base",), episodes=2, policy="scripted",
                     verifier=tiny_prm_dir, max_steps=2)
    temp = tempfile.mkdtemp(prefix="rdray", dir="/tmp")  # short: Ray's socket paths must fit 107 characters
    # Ray 2.61 otherwise generates its auth token into ~/.ray/auth_token: give it one inside the temp dir
    token = Path(temp) / "auth_token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(token))
    try:
        ray.init(num_cpus=2, include_dashboard=False, _temp_dir=temp, log_to_driver=False)
        try:
            ray_rows = evaluate(cfg, tmp_path / "ray", backend="ray", progress=False)
        finally:
            ray.shutdown()
        deadline = time.time() + 20
        while _procs_mentioning(temp) and time.time() < deadline:
            time.sleep(0.5)
        assert not _procs_mentioning(temp), _procs_mentioning(temp)
    finally:
        shutil.rmtree(temp, ignore_errors=True)
    for p, existed in had.items():
        if not existed and p.exists():
            shutil.rmtree(p, ignore_errors=True)
            pytest.fail(f"the Ray run created {p}")
    assert not os.path.exists(temp)
    local_rows = evaluate(cfg, tmp_path / "local", workers=1, progress=False)
    assert len(ray_rows) == 2
    by_key = {row_key(r): r for r in local_rows}
    for r in ray_rows:
        assert {k: r[k] for k in SAME} == {k: by_key[row_key(r)][k] for k in SAME}
    assert (tmp_path / "ray" / "results.jsonl").read_text().count("\n") == 2
