"""The same seed gives the same episode: executed actions bitwise equal, twice in one process and once each in
two processes, for the scripted and for a learned (Diffusion Policy) base, with RoVer on."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from determinism_episode import episode_actions  # noqa: E402


@pytest.mark.parametrize("policy", ["scripted", "dp"])
def test_same_seed_same_actions_in_one_process_and_across_processes(policy, tmp_path):
    a = episode_actions(policy)
    b = episode_actions(policy)
    assert a.shape == (6, 7) and np.array_equal(a, b)  # bitwise
    assert not np.array_equal(a[0], a[-1])  # the episode does something
    out = tmp_path / "other.npy"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run([sys.executable, str(HERE / "determinism_episode.py"), policy, str(out)], check=True, env=env,
                   timeout=300, capture_output=True)
    assert np.array_equal(np.load(out), a)
