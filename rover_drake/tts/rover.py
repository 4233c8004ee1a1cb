"""Algorithm 1 of the RoVer paper for one control tick, as a pure function of a score function.

`rover_select` is what `RoVerSelector` runs; it has no Drake in it so that the math can be tested directly.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from rover_drake.interfaces import ACTION_DIM, POSE_DIM, to_numpy
from rover_drake.tts.config import TtsConfig
from rover_drake.tts.expansion import expand_proposals, split_budget
from rover_drake.tts.gripper import apply_gripper, gripper_vote
from rover_drake.tts.selection import FALLBACK_FIRST_PROPOSAL, FALLBACK_NONE, select_best

FALLBACK_HOLD = "hold"  # no finite proposal at all: hold the pose (zero deltas, current gripper)

ScoreFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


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


def _score(score_fn: ScoreFn, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
    props = apply_gripper(proposals[idx], gripper_vote(proposals[idx]))
    n_clipped = 0
    if config.clip:
        props, n_clipped = clip_pose(props)
    timings = {"expand": time.perf_counter() - t0, "score": 0.0}

    M = config.num_expansions
    if score_fn is None or (props.shape[0] == 1 and M == 0 and config.refine_rounds == 0):
        # Nothing to compare: the proposal is the action (N = 1, M = 0 reproduces the base policy).
        action, extra = clip_pose(props[0][None])
        return TtsResult(
            action=action[0], candidates=props, rewards=np.full(props.shape[0], np.nan),
            directions=np.full((props.shape[0], POSE_DIM), np.nan), parents=idx.copy(), chosen=0,
            chosen_parent=int(idx[0]), nonfinite_proposals=n_bad, clipped=n_clipped + extra, timings=timings,
        )

    if condition is not None:
        condition(props)
    calls = 0
    dirs_p = None
    if config.mode == "dg" and M > 0:  # M = 0 is Best-of-N: no directions are needed
        t = time.perf_counter()
        _, dirs_p = _score(score_fn, props)  # directions at each proposal
        calls += 1
        timings["score"] += time.perf_counter() - t
    t = time.perf_counter()
    bad_dirs = 0
    cands, parents = props, idx.copy()
    if M > 0:
        exp, exp_parent, bad_dirs = expand_proposals(
            props, split_budget(M, props.shape[0]), rng, mode=config.mode, sigma=config.expansion_sigma,
            alpha=config.alpha, directions=dirs_p, clip=False,
        )
        if config.clip:
            exp, c = clip_pose(exp)
            n_clipped += c
        cands = np.concatenate([props, exp])
        parents = np.concatenate([idx, idx[exp_parent]])
    timings["expand"] += time.perf_counter() - t

    steps = _later_steps(later, idx, config.chunk_score_steps)  # [n, L, 7], L = 0 without chunk scoring
    broken = ~np.all(np.isfinite(steps), axis=(1, 2))  # a chunk with a NaN/inf step is never chosen, nor sent
    steps[broken] = 0.0
    t = time.perf_counter()
    rewards, dirs = _score(score_fn, np.concatenate([cands, steps.reshape(-1, ACTION_DIM)]))  # one batched call
    calls += 1
    timings["score"] += time.perf_counter() - t
    k = cands.shape[0]
    if steps.shape[1] > 0:
        local = np.searchsorted(idx, parents)  # each candidate's row among the finite proposals
        later_sum = rewards[k:].reshape(steps.shape[:2]).sum(axis=1)
        later_sum[broken] = np.nan
        rewards = (rewards[:k] + later_sum[local]) / (1 + steps.shape[1])
    rewards, dirs = rewards[:k], dirs[:k]
    chosen, fallback = select_best(rewards, first_proposal=0)

    if fallback != FALLBACK_FIRST_PROPOSAL and M > 0 and config.refine_rounds > 0:
        cands, rewards, dirs, parents, chosen, calls, c = _refine(
            score_fn, config, rng, cands, rewards, dirs, parents, chosen, calls, timings)
        n_clipped += c
    # Always in range when it runs; with config.clip (the default) clipping changed nothing here.
    action, c = clip_pose(cands[chosen][None])
    return TtsResult(
        action=action[0], candidates=cands, rewards=rewards, directions=dirs, parents=parents,
        chosen=chosen, chosen_parent=int(parents[chosen]), fallback=fallback, nonfinite_proposals=n_bad,
        bad_directions=bad_dirs, clipped=n_clipped + c, score_calls=calls, timings=timings,
    )


def _later_steps(later: np.ndarray | None, idx: np.ndarray, chunk_score_steps: int) -> np.ndarray:
    """The finite proposals' next `chunk_score_steps - 1` chunk steps (fewer if the chunks are shorter), pose
    clipped as they will execute; [n, 0, 7] when chunk scoring is off or there are no later steps."""
    if chunk_score_steps <= 1 or later is None:
        return np.zeros((idx.size, 0, ACTION_DIM))
    later = np.asarray(later, dtype=np.float64)
    if later.ndim != 3 or later.shape[2] != ACTION_DIM or later.shape[0] <= int(idx.max()):
        raise ValueError(f"later must have shape [N, L, {ACTION_DIM}] with a row per proposal, got {later.shape}")
    steps = later[idx, : chunk_score_steps - 1]
    n, L = steps.shape[:2]
    return clip_pose(steps.reshape(-1, ACTION_DIM))[0].reshape(n, L, ACTION_DIM)


def clip_pose(candidates: np.ndarray) -> tuple[np.ndarray, int]:
    """Candidates with the pose clipped to [-1, 1] (the gripper already carries the in-range vote), and how many
    rows clipping changed. Clipping distorts a cone that crosses a bound (its mean step shrinks); the count makes
    that visible in the diagnostics."""
    out = np.array(candidates, dtype=np.float64, copy=True)
    out[:, :POSE_DIM] = np.clip(out[:, :POSE_DIM], -1.0, 1.0)
    out[:, -1] = np.clip(out[:, -1], -1.0, 1.0)
    changed = int(np.any(out != candidates, axis=1).sum())
    return out, changed


def _refine(score_fn: ScoreFn, config: TtsConfig, rng: np.random.Generator, cands: np.ndarray, rewards: np.ndarray,
            dirs: np.ndarray, parents: np.ndarray, chosen: int, calls: int, timings: dict):
    """`config.refine_rounds` more rounds: expand M candidates around the current best (with its own direction,
    Gaussian if unusable), score them and keep the best. Returns the grown arrays, the new choice, the calls and
    the candidates clipping changed."""
    M = config.num_expansions
    n_clipped = 0
    for _ in range(config.refine_rounds):
        t = time.perf_counter()
        new, _, _ = expand_proposals(
            cands[chosen][None], np.array([M]), rng, mode=config.mode, sigma=config.expansion_sigma,
            alpha=config.alpha, directions=dirs[chosen][None] if config.mode == "dg" else None, clip=False,
        )
        if config.clip:
            new, c = clip_pose(new)
            n_clipped += c
        timings["expand"] += time.perf_counter() - t
        t = time.perf_counter()
        r_new, d_new = _score(score_fn, new)
        calls += 1
        timings["score"] += time.perf_counter() - t
        cands = np.concatenate([cands, new])
        rewards = np.concatenate([rewards, r_new])
        dirs = np.concatenate([dirs, d_new])
        parents = np.concatenate([parents, np.full(M, parents[chosen])])
        chosen, _ = select_best(rewards)  # the main call had a finite reward, so this is an argmax over finite ones
    return cands, rewards, dirs, parents, chosen, calls, n_clipped
