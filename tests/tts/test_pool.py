import numpy as np
import pytest

from rover_drake.tts import CandidatePool


def _score(actions):
    a = np.asarray(actions)
    return a[:, 0] * 10.0, np.tile(np.arange(6.0), (len(a), 1)) + a[:, :1]


def test_add_clips_and_counts_once_per_changed_row_only_when_clip_is_on():
    rows = np.array([[1.5, 0, 0, 0, 0, 0, -1.0], [0.2, 0, 0, 0, 0, -2.0, 1.0], [0.1] * 7])
    pool = CandidatePool(clip=True)
    stored = pool.add(rows, np.array([0, 1, 2]))
    assert pool.clipped == 2 and stored[0, 0] == 1.0 and stored[1, 5] == -1.0
    np.testing.assert_array_equal(pool.candidates, stored)
    assert pool.action(0)[0] == 1.0 and pool.clipped == 2  # already in range: executing it changes nothing
    raw = CandidatePool(clip=False)
    raw.add(rows, np.array([0, 1, 2]))
    assert raw.clipped == 0 and raw.candidates[0, 0] == 1.5
    assert raw.action(0)[0] == 1.0 and raw.clipped == 1  # the executed action is always in range


def test_score_records_only_the_new_candidates_and_returns_the_extra_rows():
    pool = CandidatePool(clip=True)
    pool.add(np.full((2, 7), 0.1), np.array([0, 1]))
    extra_r, extra_d = pool.score(_score, extra=np.full((3, 7), 0.5))
    assert pool.rewards.shape == (2,) and pool.directions.shape == (2, 6) and extra_r.shape == (3,)
    np.testing.assert_allclose(extra_r, 5.0)
    np.testing.assert_allclose(extra_d[:, 0], 0.5)
    pool.add(np.full((4, 7), 0.3), np.full(4, 1))
    pool.score(_score)
    np.testing.assert_allclose(pool.rewards, [1.0, 1.0, 3.0, 3.0, 3.0, 3.0])
    assert pool.parents.tolist() == [0, 1, 1, 1, 1, 1] and pool.directions.shape == (6, 6)
    assert pool.directions_at(_score, np.zeros((2, 7))).shape == (2, 6)
    assert pool.score_calls == 3 and pool.rewards.shape == (6,)  # a direction probe records no rewards


def test_a_score_of_the_wrong_shape_is_refused():
    pool = CandidatePool(clip=True)
    pool.add(np.zeros((3, 7)), np.arange(3))
    with pytest.raises(ValueError, match="rewards of shape"):
        pool.score(lambda a: (np.zeros(2), np.zeros((3, 6))))
