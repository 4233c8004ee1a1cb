"""The same seeds give the same episodes, selections and diagnostics as the recorded fixture.

The fixture (`tests/fixtures/behaviour.npz`, written by `tests/fixtures/record_behaviour.py`) was recorded before
the house was tidied; a refactor that changes what runs, what is chosen or what is scored fails here.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
_spec = importlib.util.spec_from_file_location("record_behaviour", FIXTURES / "record_behaviour.py")
record_behaviour = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(record_behaviour)


@pytest.fixture(scope="module")
def recorded():
    return dict(np.load(record_behaviour.FIXTURE))


@pytest.fixture(scope="module")
def prm():
    import torch

    torch.set_num_threads(1)
    return record_behaviour.make_prm()


@pytest.mark.parametrize("case", list(record_behaviour.CASES))
def test_loop_case_matches_the_recording(case, prm, recorded):
    now = record_behaviour.run_case(case, prm)
    assert np.array_equal(now["chosen"], recorded[f"{case}/chosen"])
    assert np.array_equal(now["chosen_parent"], recorded[f"{case}/chosen_parent"])
    assert np.array_equal(now["steps"], recorded[f"{case}/steps"])
    # The first tick sees the recorded observation exactly, so it agrees to fp32 rounding. Later ticks drift:
    # CPUs with other SIMD kernels round the PRM differently (recorded on an Intel Xeon; an AVX2 EPYC is up to
    # 3e-7 off at tick 0) and contact amplifies that to ~1e-4 in an action, ~1e-3 in a reward by tick 8.
    # A changed selection still fails the exact index checks above.
    np.testing.assert_allclose(now["action"][0], recorded[f"{case}/action"][0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(now["rewards"][0], recorded[f"{case}/rewards"][0], rtol=0, atol=1e-5, equal_nan=True)
    np.testing.assert_allclose(now["action"], recorded[f"{case}/action"], rtol=0, atol=1e-3)
    np.testing.assert_allclose(now["rewards"], recorded[f"{case}/rewards"], rtol=0, atol=5e-3, equal_nan=True)
    # the diagnostics' cumulative counters, tick by tick and counter by counter (RECORDED_COUNTERS' order)
    assert now["counts"].shape == (record_behaviour.TICKS, len(record_behaviour.RECORDED_COUNTERS))
    np.testing.assert_array_equal(now["counts"], recorded[f"{case}/counts"])
    assert np.isfinite(now["action"]).all()  # whatever failed, the robot got a finite action
    np.testing.assert_allclose(now["q_default"], recorded[f"{case}/q_default"], atol=1e-12)


def test_expert_episode_matches_the_recording(recorded):
    now = record_behaviour.expert_case()
    for key in ("action", "state", "overhead_sum", "steps"):
        np.testing.assert_allclose(now[key], recorded[f"expert/{key}"], rtol=0, atol=1e-6, err_msg=key)


def test_recorded_cases_are_not_degenerate(recorded):
    """The recording itself must be able to catch a change: rewards vary and choices are not all the first."""
    r = recorded["dg/rewards"]
    assert np.nanstd(r, axis=1).min() > 1e-3
    assert len(set(recorded["dg/chosen"].tolist())) > 1
    assert len(set(recorded["random/chosen"].tolist())) > 1
    assert not np.array_equal(recorded["dg/action"], recorded["random/action"])
    # the faults case moves each counter, on the ticks where its failure was planted
    counts = dict(zip(record_behaviour.RECORDED_COUNTERS, recorded["faults/counts"].T))
    steps = {name: np.flatnonzero(np.diff(c, prepend=0.0)).tolist() for name, c in counts.items()}
    rb = record_behaviour
    assert steps["nonfinite_proposals"] == sorted(rb.NAN_PROPOSAL_TICKS)
    assert steps["hold"] == [t for t, n in rb.NAN_PROPOSAL_TICKS.items() if n == rb.CASES["faults"]["N"]]
    assert rb.NAN_DIRECTION_TICK in steps["bad_directions"]
    assert steps["best_finite"] == [rb.NAN_REWARD_TICK]
    assert steps["prm_refused"] == steps["first_finite_proposal"] == [rb.REFUSED_TICK]
    assert recorded["faults/chosen"][3] == -1 and np.all(recorded["faults/action"][3, :6] == 0)  # held
