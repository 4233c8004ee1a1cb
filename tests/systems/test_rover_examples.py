"""The shipped examples run end to end (a few ticks) and print what they promise."""

import json
import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture()
def example_module():
    sys.path.insert(0, str(EXAMPLES))
    try:
        import dual_arm_pick_place

        yield dual_arm_pick_place
    finally:
        sys.path.remove(str(EXAMPLES))


def test_pick_place_example_prints_one_json_line_and_writes_a_video(example_module, tmp_path, capsys, video_check):
    video = tmp_path / "run.mp4"
    assert example_module.main(["--max-steps", "3", "--N", "2", "--M", "4", "--video", str(video)]) == 0
    out = capsys.readouterr()
    lines = [line for line in out.out.splitlines() if line.strip()]
    assert len(lines) == 1
    summary = json.loads(lines[0])
    assert {"success", "steps", "wall_s", "sim_s", "tick_ms"} <= set(summary)
    assert summary["steps"] == 3 and summary["N"] == 2 and summary["M"] == 4
    assert "verifier: the default verifier: " in out.err  # says which verifier it used
    assert summary["verifier"].startswith("the default verifier: ") and summary["rover"]
    video_check(video, "pick_place", "seen", 0, ticks=3)  # one frame per tick, the first the scene's start


def test_pick_place_example_takes_the_locator_verifier(example_module, capsys):
    from rover_drake.paths import checkpoints_dir

    folder = str(checkpoints_dir() / "locator")
    assert example_module.main(["--max-steps", "2", "--N", "2", "--M", "2", "--task", "stack_bowls",
                                "--verifier", folder]) == 0
    out = capsys.readouterr()
    assert f"verifier: locator verifier {folder} (stack_bowls)" in out.err
    assert json.loads(out.out.splitlines()[-1])["verifier"] == f"locator verifier {folder} (stack_bowls)"


def test_pick_place_example_takes_the_prm_by_path_and_the_old_flag(example_module, capsys):
    from rover_drake.paths import checkpoints_dir

    folder = str(checkpoints_dir() / "prm_small")
    assert example_module.main(["--max-steps", "1", "--N", "2", "--M", "2", "--policy", "scripted",
                                "--prm", folder]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["verifier"] == f"PRM checkpoint {folder}"


def test_custom_diagram_example_runs(capsys):
    runpy.run_path(str(EXAMPLES / "custom_diagram.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "chose candidate" in out and "verifier: the default verifier: " in out
