import numpy as np
import pytest

from rover_drake.systems.values import HandleScorer, PrmHandle


class _Prm:
    """Rewards: minus the distance to the cache's target; refuses (FloatingPointError) while `refuse` is set."""

    def __init__(self, refuse=False):
        self.refuse, self.conditioned_on = refuse, []

    def condition(self, cache, proposals):
        self.conditioned_on.append(np.array(proposals))
        return proposals[:, :6].mean(0)

    def score(self, cache, actions):
        if self.refuse:
            raise FloatingPointError("refused")
        return -np.linalg.norm(actions[:, :6] - cache, axis=1), np.zeros((len(actions), 6))


def test_a_pulled_handle_is_pulled_once_at_the_first_call_and_conditioned_on_the_proposals():
    prm, pulls = _Prm(), []

    def pull():
        pulls.append(1)
        return PrmHandle(prm, np.zeros(6))

    scorer = HandleScorer(pull=pull)
    props = np.full((2, 7), 0.5)
    scorer.condition(props)
    assert pulls == [] and scorer.handle is None  # nothing pulled before a score is needed
    r, _ = scorer(np.zeros((3, 7)))
    r2, _ = scorer(np.full((1, 7), 0.5))
    assert pulls == [1] and len(prm.conditioned_on) == 1 and scorer.eval_s >= 0.0
    np.testing.assert_allclose(r, -np.sqrt(6 * 0.25), rtol=1e-6)
    np.testing.assert_allclose(r2, 0.0, atol=1e-6)


def test_a_refusal_propagates_unless_tolerated_then_it_scores_nan_and_is_counted():
    handle = PrmHandle(_Prm(refuse=True), np.zeros(6))
    with pytest.raises(FloatingPointError):
        HandleScorer(handle)(np.zeros((2, 7)))
    tolerant = HandleScorer(handle, tolerate_refusal=True)
    r, d = tolerant(np.zeros((2, 7)))
    tolerant(np.zeros((4, 7)))
    assert tolerant.refused == 2 and np.isnan(r).all() and d.shape == (2, 6) and np.isnan(d).all()


def test_a_handle_or_a_pull_is_needed_not_both():
    for kw in ({}, {"handle": PrmHandle(_Prm(), None), "pull": lambda: None}):
        with pytest.raises(ValueError, match="either a PrmHandle or a pull"):
            HandleScorer(**kw)
