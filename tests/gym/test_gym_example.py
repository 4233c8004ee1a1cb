"""examples/gym_rover.py: the base policy with and without RoVer through the gym env, for a few steps."""

import json
import sys
from pathlib import Path

import pytest

pytest.importorskip("gymnasium")

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_gym_example_runs_three_steps_and_prints_json(capsys):
    sys.path.insert(0, str(EXAMPLES))
    try:
        import gym_rover
    finally:
        sys.path.remove(str(EXAMPLES))
    assert gym_rover.main(["--max-steps", "3", "--N", "2", "--M", "4"]) == 0
    out = capsys.readouterr()
    lines = [line for line in out.out.splitlines() if line.strip()]
    assert len(lines) == 1
    summary = json.loads(lines[0])
    assert (summary["N"], summary["M"]) == (2, 4)
    for run in ("base", "rover"):
        assert summary[run]["steps"] == 3 and {"success", "reward", "wall_s"} <= set(summary[run])
    assert "verifier: " in out.err and summary["verifier"].startswith("the default verifier: ")
    assert summary["policy"].startswith("the scripted expert")  # the suite's default policy (tests/conftest.py)
