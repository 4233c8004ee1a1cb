"""The reference verifiers: the oracle (the scripted expert) and consensus (the proposals' mean), as score functions.

`OracleScorer` and `ConsensusScorer` have the verifier interface (`pre_encode(obs) -> cache`, `score(cache, actions)
-> (rewards, directions)`), so they plug into the same PrmSystem and RoVerSelector as a real PRM and the
candidates come from the one code path of Algorithm 1 (`rover_select`). As the methods "oracle" and "consensus"
they run in mode "random": the candidate set is the N policy proposals plus M Gaussian expansions
N(0, sigma^2 I6) (the rover_random set).

- oracle: reward = -|pose(candidate) - pose(expert)| (Euclidean, 6-D pose, normalized action units) where the
  expert action is the task's scripted expert on this tick's observation (`obs["privileged"]`; the loop carries it
  for learned policies through `LoopSettings(privileged=True)`). It picks the candidate nearest to the expert:
  an upper bound on what any verifier could buy from this candidate set. Its direction is the unit vector from
  the candidate's pose to the expert's (zeros at the expert itself), so that RoVer-DG with the verifier
  "oracle" is the upper bound of direction-guided expansion: a perfect reward and a perfect direction.
- consensus: reward = -|pose(candidate) - mean pose of the N proposals|: the candidate nearest to the proposals'
  mean, no verifier. The proposals are the first N rows that `rover_select` scores (it puts them first); when
  some proposals were non-finite and dropped (counted in `nonfinite_proposals`), the first N rows include
  expansions, a small bias in that fault case only. Its directions are zeros (no cone can be oriented by them:
  direction-guided expansion falls back to Gaussian).
"""

from __future__ import annotations

import numpy as np

from rover_drake.interfaces import POSE_DIM


def expert_action(task, obs: dict) -> np.ndarray:
    """The task's noise-free scripted expert action (world frame, [7]) for an observation with `privileged`."""
    priv = obs.get("privileged") or {}
    if "scene" not in priv:
        raise ValueError('the expert needs obs["privileged"]["scene"]: build the loop with privileged=True')
    return np.asarray(task.expert_action(priv["scene"], obs), dtype=np.float64).reshape(-1)


def proposal_mean(proposals: np.ndarray) -> np.ndarray:
    """The mean pose [6] of a tick's proposals [N, 7] (the consensus of the policy's samples)."""
    return np.asarray(proposals, dtype=np.float64)[:, :POSE_DIM].mean(axis=0)


def _offsets(actions: np.ndarray, target: np.ndarray) -> np.ndarray:
    """[K, 6]: one target action's pose (clipped to [-1, 1], the range candidates live in) minus each candidate's."""
    t = np.clip(np.asarray(target, dtype=np.float64).reshape(-1)[:POSE_DIM], -1.0, 1.0)
    return t[None] - np.asarray(actions, dtype=np.float64)[:, :POSE_DIM]


def pose_distance(actions: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Euclidean distance in the 6-D pose between candidates [K, 7] and one target action (its pose clipped)."""
    return np.linalg.norm(_offsets(actions, target), axis=1)


class OracleScorer:
    """PRM-like: rewards are minus the pose distance to the scripted expert's action of this tick."""

    def __init__(self, task) -> None:
        if isinstance(task, str):
            from rover_drake.tasks import get_task

            task = get_task(task)
        self.task = task

    def pre_encode(self, obs: dict) -> np.ndarray:
        return expert_action(self.task, obs)

    def score(self, cache: np.ndarray, actions: np.ndarray):
        return -pose_distance(actions, cache), way_to(actions, cache)


def way_to(actions: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Unit directions [K, 6] from candidates' poses [K, 7] to one target action's pose (clipped, as in
    `pose_distance`); a zero row where a candidate is already there."""
    d = _offsets(actions, target)
    n = np.linalg.norm(d, axis=1, keepdims=True)
    return np.divide(d, n, out=np.zeros_like(d), where=n > 1e-12)


class ConsensusScorer:
    """PRM-like: rewards are minus the pose distance to the mean of the first `num_proposals` candidates (the
    proposals)."""

    def __init__(self, num_proposals: int) -> None:
        if int(num_proposals) != num_proposals or num_proposals < 1:
            raise ValueError(f"num_proposals must be an integer >= 1, got {num_proposals!r}")
        self.num_proposals = int(num_proposals)

    def pre_encode(self, obs: dict) -> None:
        return None

    def score(self, cache, actions: np.ndarray):
        actions = np.asarray(actions, dtype=np.float64)
        mean = proposal_mean(actions[: self.num_proposals])
        return -pose_distance(actions, mean), np.zeros((len(actions), POSE_DIM))
