"""Drake's differential-IK warnings: counted per episode (`ik_stuck_ticks`), not logged per change."""

import contextlib
import logging

import numpy as np
import pytest

import rover_drake.rollout.episode as episode
from rover_drake.policies import ScriptedNoisyPolicy
from rover_drake.systems.loop import build_loop
from rover_drake.tasks import get_task

# A constant pull out of the arm's reach (x back, y left, z down): the IK saturates after ~2 s and stays so.
UNREACHABLE_BIAS = np.array([-1.0, 1.0, -1.0, 0.0, 0.0, 0.0])


class Lines(logging.Handler):
    def __init__(self):
        super().__init__()
        self.lines = []

    def emit(self, record):
        self.lines.append(record.getMessage())


def _saturating_episode(max_steps=40, bias=UNREACHABLE_BIAS):
    task = get_task("pick_place")
    loop = build_loop(task, task.sample_scene(0, "seen"), policy=ScriptedNoisyPolicy(task, pose_noise=0.0, bias=bias),
                      rover=False, cameras=False)
    return episode.run_episode(loop, seed=0, max_steps=max_steps, stop_on_failure=False)


@pytest.fixture
def drake_lines():
    logger = logging.getLogger("drake")
    handler = Lines()
    logger.addHandler(handler)
    filters, level = list(logger.filters), logger.level
    yield handler.lines
    logger.removeHandler(handler)
    assert (list(logger.filters), logger.level) == (filters, level)  # the runner restored the logger


def test_saturated_ik_is_counted_not_logged(drake_lines, capfd):
    result = _saturating_episode()
    assert result.ik_stuck_ticks > 10, result.ik_stuck_ticks
    assert result.as_dict()["ik_stuck_ticks"] == result.ik_stuck_ticks
    assert not [line for line in drake_lines if "Differential IK" in line]
    assert "Differential IK" not in capfd.readouterr().err


def test_without_the_runner_filter_drake_logs_it(drake_lines, monkeypatch):
    # the same episode with the filter off: Drake does warn, so the test above checks a real suppression
    monkeypatch.setattr(episode, "quiet_ik_status", contextlib.nullcontext)
    result = _saturating_episode()
    assert result.ik_stuck_ticks > 10
    assert any(line.startswith('Differential IK started returning status:"stuck"') for line in drake_lines)


def test_other_drake_warnings_still_pass(drake_lines):
    with episode.quiet_ik_status():
        logging.getLogger("drake").warning("something else")
        logging.getLogger("drake").warning('Differential IK started returning status:"stuck" at time 1.0.')
    logging.getLogger("drake").warning('Differential IK started finding solutions again at time 2.0.')
    assert drake_lines == ["something else", "Differential IK started finding solutions again at time 2.0."]


def test_a_reachable_episode_counts_none():
    assert _saturating_episode(max_steps=15, bias=np.zeros(6)).ik_stuck_ticks == 0
