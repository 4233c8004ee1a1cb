"""The candidates of one control tick as Algorithm 1 grows them: where they are clipped, counted and scored."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from rover_drake.interfaces import ACTION_DIM, POSE_DIM, to_numpy

ScoreFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def clip_pose(candidates: np.ndarray) -> tuple[np.ndarray, int]:
    """Candidates with the pose clipped to [-1, 1] (the gripper already carries the in-range vote), and how many
    rows clipping changed. Clipping distorts a cone that crosses a bound (its mean step shrinks); the count makes
    that visible in the diagnostics."""
    out = np.array(candidates, dtype=np.float64, copy=True)
    out[:, :POSE_DIM] = np.clip(out[:, :POSE_DIM], -1.0, 1.0)
    out[:, -1] = np.clip(out[:, -1], -1.0, 1.0)
    changed = int(np.any(out != candidates, axis=1).sum())
    return out, changed


def score_checked(score_fn: ScoreFn, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The one place a PRM's outputs (torch tensors or arrays) become float64 numpy, checked for shape."""
    rewards, dirs = score_fn(actions)
    rewards = to_numpy(rewards).reshape(-1)
    dirs = to_numpy(dirs)
    k = actions.shape[0]
    if rewards.shape != (k,):
        raise ValueError(f"PRM score must return rewards of shape [{k}], got {rewards.shape}")
    if dirs.shape != (k, POSE_DIM):
        raise ValueError(f"PRM score must return directions of shape [{k}, {POSE_DIM}], got {dirs.shape}")
    return rewards, dirs


@dataclass
class CandidatePool:
    """One tick's candidates in the order they were added (the proposals first), with the scores of those scored.

    `add` clips a new batch's pose to [-1, 1] when `clip` is set (so that the scored action is the executed one)
    and `action` clips the chosen one for execution; both count the rows clipping changed in `clipped`. `score`
    and `directions_at` make the score calls, counted in `score_calls` and timed in `timings["score"]`.
    """

    clip: bool
    candidates: np.ndarray = field(default_factory=lambda: np.zeros((0, ACTION_DIM)))  # [K, 7] world frame
    parents: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # [K] proposal index
    rewards: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [k] for the first k candidates, k <= K
    directions: np.ndarray = field(default_factory=lambda: np.zeros((0, POSE_DIM)))  # [k, 6]
    clipped: int = 0
    score_calls: int = 0
    timings: dict = field(default_factory=lambda: {"expand": 0.0, "score": 0.0})  # seconds

    def add(self, actions: np.ndarray, parents: np.ndarray) -> np.ndarray:
        """Appends candidates [n, 7] that came from the proposals `parents` [n]; returns them as stored."""
        if self.clip:
            actions = self._clipped(actions)
        if self.candidates.shape[0] == 0:
            self.candidates, self.parents = actions, np.array(parents, copy=True)
        else:
            self.candidates = np.concatenate([self.candidates, actions])
            self.parents = np.concatenate([self.parents, parents])
        return actions

    def score(self, score_fn: ScoreFn, extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Scores the candidates added since the last score call, with `extra` rows [E, 7] (not candidates) in the
        same batched call, and records the candidates' rewards and directions. Returns the extra rows' (rewards
        [E], directions [E, 6])."""
        new = self.candidates[self.rewards.shape[0]:]
        batch = new if extra is None else np.concatenate([new, extra])
        rewards, dirs = self._call(score_fn, batch)
        k = new.shape[0]
        if self.rewards.shape[0] == 0:
            self.rewards, self.directions = rewards[:k], dirs[:k]
        else:
            self.rewards = np.concatenate([self.rewards, rewards[:k]])
            self.directions = np.concatenate([self.directions, dirs[:k]])
        return rewards[k:], dirs[k:]

    def directions_at(self, score_fn: ScoreFn, actions: np.ndarray) -> np.ndarray:
        """The PRM's directions [n, 6] at `actions` [n, 7] (one score call; the rewards are not kept)."""
        return self._call(score_fn, actions)[1]

    def action(self, i: int) -> np.ndarray:
        """Candidate i [7] as it executes: pose clipped to [-1, 1] (a change only where `clip` is off)."""
        return self._clipped(self.candidates[i][None])[0]

    def _clipped(self, actions: np.ndarray) -> np.ndarray:
        out, changed = clip_pose(actions)
        self.clipped += changed
        return out

    def _call(self, score_fn: ScoreFn, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = time.perf_counter()
        out = score_checked(score_fn, actions)
        self.score_calls += 1
        self.timings["score"] += time.perf_counter() - t
        return out
