"""Algorithm 1 of the RoVer paper for one control tick, as a pure function of a score function.

`rover_select` is what `RoVerSelector` runs; it has no Drake in it so that the math can be tested directly.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from rover_drake.interfaces import ACTION_DIM, POSE_DIM
from rover_drake.tts.config import TtsConfig
from rover_drake.tts.expansion import expand_proposals, split_budget
from rover_drake.tts.gripper import apply_gripper, gripper_vote
from rover_drake.tts.pool import CandidatePool, ScoreFn, clip_pose
from rover_drake.tts.selection import FALLBACK_FIRST_PROPOSAL, FALLBACK_NONE, select_best

FALLBACK_HOLD = "hold"  # no finite proposal at all: hold the pose (zero deltas, current gripper)

@dataclass
class TtsResult:
    """What one tick of test-time scaling did (the selector's diagnostics carry it)."""

    action: np.ndarray  # [7], world frame, always finite
    candidates: np.ndarray  # [K, 7] scored in the main call (proposals first), then any refinement candidates
    rewards: np.ndarray  # [K]; with chunk scoring (chunk_score_steps > 1) the chunk scores the argmax ran on
    directions: np.ndarray  # [K, 6]
    parents: np.ndarray  # [K] index of the proposal each candidate came from
    chosen: int  # index into candidates (-1 when the hold fallback acted)
    chosen_parent: int  # proposal index the chosen candidate came from (-1 for hold)
    fallback: str = FALLBACK_NONE
    nonfinite_proposals: int = 0
    bad_directions: int = 0
    clipped: int = 0  # candidates (proposals included) whose pose clipping to [-1, 1] changed
    score_calls: int = 0
    timings: dict = field(default_factory=dict)  # seconds: "expand", "score"


def hold_action(state: np.ndarray | None) -> np.ndarray:
    """Zero pose deltas and the gripper as last commanded (state[7] is the 'closed' one-hot)."""
    g = -1.0
    if state is not None:
        s = np.asarray(state, dtype=np.float64).reshape(-1)
        if s.shape[0] >= 8 and np.isfinite(s[7]) and s[7] > 0.5:
            g = 1.0
    out = np.zeros(ACTION_DIM)
    out[-1] = g
    return out


def rover_select(
    proposals: np.ndarray,
    score_fn: ScoreFn | None,
    config: TtsConfig,
    rng: np.random.Generator,
    hold: np.ndarray | None = None,
    later: np.ndarray | None = None,
    condition: Callable[[np.ndarray], None] | None = None,
) -> TtsResult:
    """Expand N world-frame proposals, score all candidates in one batched call and return the argmax.

    Args:
        proposals: [N, 7] world-frame actions (N may differ from config.num_proposals; M is split across the
            finite ones). Rows with NaN/inf are dropped and counted.
        score_fn: actions [K, 7] -> (rewards [K], directions [K, 6]) for this tick's cached observation. None (or
            N = 1 with M = 0) skips scoring: the single finite proposal executes.
        hold: the action used when no proposal is finite (default: `hold_action(None)`).
        later: [N, L, 7] world-frame later steps of each proposal's chunk (rows as in `proposals`), read when
            `config.chunk_score_steps` S > 1: a candidate's reward is then the mean over itself and its parent's
            next min(S - 1, L) steps, scored in the same batched call. None (single actions): first-action scores.
        condition: called once, before the first score call, with the proposals as they are scored ([n, 7], the
            finite rows, gripper voted, poses clipped): how a PRM that conditions on them learns this tick's.
    """
    proposals = np.asarray(proposals, dtype=np.float64)
    if proposals.ndim != 2 or proposals.shape[1] != ACTION_DIM or proposals.shape[0] < 1:
        raise ValueError(f"proposals must have shape [N, {ACTION_DIM}] with N >= 1, got {proposals.shape}")
    t0 = time.perf_counter()
    finite_rows = np.all(np.isfinite(proposals), axis=1)
    n_bad = int((~finite_rows).sum())
    idx = np.flatnonzero(finite_rows)
    if idx.size == 0:
        act = hold_action(None) if hold is None else np.asarray(hold, dtype=np.float64).copy()
        return TtsResult(
            action=act, candidates=np.zeros((0, ACTION_DIM)), rewards=np.zeros(0), directions=np.zeros((0, POSE_DIM)),
            parents=np.zeros(0, dtype=np.int64), chosen=-1, chosen_parent=-1, fallback=FALLBACK_HOLD,
            nonfinite_proposals=n_bad, timings={"expand": time.perf_counter() - t0, "score": 0.0},
        )
    pool = CandidatePool(clip=config.clip)
    props = pool.add(apply_gripper(proposals[idx], gripper_vote(proposals[idx])), idx)
    pool.timings["expand"] += time.perf_counter() - t0

    M = config.num_expansions
    if score_fn is None or (props.shape[0] == 1 and M == 0 and config.refine_rounds == 0):
        # Nothing to compare: the proposal is the action (N = 1, M = 0 reproduces the base policy).
        k = props.shape[0]
        return TtsResult(
            action=pool.action(0), candidates=props, rewards=np.full(k, np.nan),
            directions=np.full((k, POSE_DIM), np.nan), parents=pool.parents, chosen=0,
            chosen_parent=int(idx[0]), nonfinite_proposals=n_bad, clipped=pool.clipped, timings=pool.timings,
        )

    if condition is not None:
        condition(props)
    dirs_p = None
    if config.mode == "dg" and M > 0:  # M = 0 is Best-of-N: no directions are needed
        dirs_p = pool.directions_at(score_fn, props)  # directions at each proposal
    t = time.perf_counter()
    bad_dirs = 0
    if M > 0:
        exp, exp_parent, bad_dirs = expand_proposals(
            props, split_budget(M, props.shape[0]), rng, mode=config.mode, sigma=config.expansion_sigma,
            alpha=config.alpha, directions=dirs_p, clip=False,
        )
        pool.add(exp, idx[exp_parent])
    pool.timings["expand"] += time.perf_counter() - t

    steps = _later_steps(later, idx, config.chunk_score_steps)  # [n, L, 7], L = 0 without chunk scoring
    broken = ~np.all(np.isfinite(steps), axis=(1, 2))  # a chunk with a NaN/inf step is never chosen, nor sent
    steps[broken] = 0.0
    later_rewards, _ = pool.score(score_fn, extra=steps.reshape(-1, ACTION_DIM))  # one batched call
    if steps.shape[1] > 0:
        local = np.searchsorted(idx, pool.parents)  # each candidate's row among the finite proposals
        later_sum = later_rewards.reshape(steps.shape[:2]).sum(axis=1)
        later_sum[broken] = np.nan
        pool.rewards = (pool.rewards + later_sum[local]) / (1 + steps.shape[1])
    chosen, fallback = select_best(pool.rewards, first_proposal=0)

    if fallback != FALLBACK_FIRST_PROPOSAL and M > 0 and config.refine_rounds > 0:
        chosen = _refine(pool, score_fn, config, rng, chosen)
    # Always in range when it runs; with config.clip (the default) clipping changed nothing here.
    action = pool.action(chosen)
    return TtsResult(
        action=action, candidates=pool.candidates, rewards=pool.rewards, directions=pool.directions,
        parents=pool.parents, chosen=chosen, chosen_parent=int(pool.parents[chosen]), fallback=fallback,
        nonfinite_proposals=n_bad, bad_directions=bad_dirs, clipped=pool.clipped, score_calls=pool.score_calls,
        timings=pool.timings,
    )


def _later_steps(later: np.ndarray | None, idx: np.ndarray, chunk_score_steps: int) -> np.ndarray:
    """The finite proposals' next `chunk_score_steps - 1` chunk steps (fewer if the chunks are shorter), pose
    clipped as they will execute; [n, 0, 7] when chunk scoring is off or there are no later steps. Not counted in
    `clipped`: the selector counts a later step when it executes."""
    if chunk_score_steps <= 1 or later is None:
        return np.zeros((idx.size, 0, ACTION_DIM))
    later = np.asarray(later, dtype=np.float64)
    if later.ndim != 3 or later.shape[2] != ACTION_DIM or later.shape[0] <= int(idx.max()):
        raise ValueError(f"later must have shape [N, L, {ACTION_DIM}] with a row per proposal, got {later.shape}")
    steps = later[idx, : chunk_score_steps - 1]
    n, L = steps.shape[:2]
    return clip_pose(steps.reshape(-1, ACTION_DIM))[0].reshape(n, L, ACTION_DIM)


def _refine(pool: CandidatePool, score_fn: ScoreFn, config: TtsConfig, rng: np.random.Generator, chosen: int) -> int:
    """`config.refine_rounds` more rounds: expand M candidates around the current best (with its own direction,
    Gaussian if unusable), score them into the pool and keep the best. Returns the new choice."""
    M = config.num_expansions
    for _ in range(config.refine_rounds):
        t = time.perf_counter()
        new, _, _ = expand_proposals(
            pool.candidates[chosen][None], np.array([M]), rng, mode=config.mode, sigma=config.expansion_sigma,
            alpha=config.alpha, directions=pool.directions[chosen][None] if config.mode == "dg" else None,
            clip=False,
        )
        pool.add(new, np.full(M, pool.parents[chosen]))
        pool.timings["expand"] += time.perf_counter() - t
        pool.score(score_fn)
        chosen, _ = select_best(pool.rewards)  # the main call had a finite reward: an argmax over finite ones
    return chosen
