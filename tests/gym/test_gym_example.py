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


def _example():
    sys.path.insert(0, str(EXAMPLES))
    try:
        import gym_rover
    finally:
        sys.path.remove(str(EXAMPLES))
    return gym_rover


def test_gym_example_runs_the_diffusion_policy_in_chunks_under_a_named_verifier(capsys):
    from rover_drake.paths import checkpoints_dir

    if not (checkpoints_dir() / "dp" / "model.safetensors").is_file():
        pytest.skip("no shipped Diffusion Policy")
    folder = str(checkpoints_dir() / "prm_small")
    assert _example().main(["--policy", "dp", "--verifier", folder, "--max-steps", "5", "--N", "2", "--M", "2",
                            "--task", "pick_place"]) == 0
    summary = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert summary["policy"].startswith("the Diffusion Policy") and summary["verifier"] == f"PRM checkpoint {folder}"
    assert summary["base"]["steps"] == summary["rover"]["steps"] == 5  # past the first Ta = 4 chunk


def test_the_policy_history_stacks_the_last_frames_oldest_first():
    import numpy as np

    frames = [{"overhead": np.full((2, 2, 3), i, np.uint8), "wrist": np.full((2, 2, 3), i, np.uint8),
               "state": np.full(8, float(i)), "instruction": "x", "t": i} for i in range(3)]
    gym_rover = _example()
    first = gym_rover.with_history(frames[:1], 2)
    assert first["overhead"].shape == (2, 2, 2, 3) and first["state"][:, 0].tolist() == [0.0, 0.0]
    last = gym_rover.with_history(frames, 2)
    assert last["state"][:, 0].tolist() == [1.0, 2.0] and last["wrist"][:, 0, 0, 0].tolist() == [1, 2]
    assert last["t"] == 2 and gym_rover.with_history(frames, 1) is frames[-1]
