"""Per tick, what each expansion gives the selector: the PRM's cone, a cone along the true way to the expert, and
random expansion, from the same DP proposals.

    python research/prm_locator/expansion_per_tick.py --data V/pick_place_unseen_position_52300 ... \
        --verifier models/checkpoints/prm_locator_hue --out OUT.json

At every `stride`-th tick of recorded (validation) episodes the shipped DP draws N proposals; each of three
expansions adds M = 3N candidates (Algorithm 1's budget at K = 4N):
- `dg_prm`: the cone around the PRM's direction at each proposal (RoVer-DG);
- `dg_oracle`: the cone around the unit way from each proposal to the expert (`OracleScorer`'s direction);
- `random`: Gaussian N(0, sigma^2 I6) (rover_random).
With `--modes`, two more, each with a perfect step length: the cone's sigma at each proposal is that proposal's
own distance to the expert in place of `sigma` (what a PRM that also predicted the distance could reach):
- `reach_prm`: around the PRM's direction;
- `reach_oracle`: around the way to the expert.
`reach_prm` also reports how the PRM's direction at the proposals agrees with their offset to the expert
(`direction_stats`).
Per expansion, in the 6-D pose (normalized units), the means over ticks of: the distance to the expert of the
nearest candidate (`best`, what a perfect reward could pick), of the PRM's argmax (`chosen`), and the share of
expansions closer to the expert than their proposal (`closer`). `first` is the first proposal's distance, what
the base executes. Per task and "all".
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import numpy as np

MODES = ("dg_prm", "dg_oracle", "random")
REACH = ("reach_prm", "reach_oracle")


def main() -> None:
    import torch

    from rover_drake.data import EpisodeDataset
    from rover_drake.eval.action_analysis import first_actions, policy_observation, recorded_ticks
    from rover_drake.rollout.settings import LoopSettings, make_policy
    from rover_drake.systems.values import HandleScorer, PrmHandle
    from rover_drake.tts import TtsConfig, rover_select
    from rover_drake.verifiers.factory import bound_to, load_verifier
    from rover_drake.verifiers.reference import pose_distance, way_to

    ap = argparse.ArgumentParser()
    ap.add_argument("--data", nargs="+", required=True)
    ap.add_argument("--verifier", required=True)
    ap.add_argument("--N", type=int, default=8)
    ap.add_argument("--sigma", type=float, default=0.1)
    ap.add_argument("--stride", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES + REACH)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    torch.set_num_threads(1)

    episodes = [ep for folder in args.data for ep in EpisodeDataset(folder)]
    tasks = sorted({str(ep.meta["task"]) for ep in episodes})
    bound = "task" in bound_to(args.verifier, 0.0)
    verifiers = {t: load_verifier(args.verifier, task=t if bound else None, kinds=("prm", "locator"))[0] for t in tasks}
    source, _ = make_policy(LoopSettings(policy="dp"), None)
    n_obs = int(getattr(source, "n_obs_steps", 1))
    rng = np.random.default_rng(args.seed)
    sums: dict[str, dict[str, float]] = {}
    rows: dict[str, list[np.ndarray]] = {}  # per proposal: the offset to the expert and the PRM direction

    def add(key: str, name: str, value: float) -> None:
        sums.setdefault(key, {}).setdefault(name, 0.0)
        sums[key][name] += value

    for ep, arrays, t, obs in recorded_ticks(episodes, args.stride, n_obs, "expansions", True):
        task = str(ep.meta["task"])
        keys = (task, f"{task}/{ep.meta.get('condition', '?')}", "all")
        expert = obs["expert_action"]
        props = first_actions(source, obs, args.N, rng)
        v = verifiers[task]
        cache = v.pre_encode(policy_observation(arrays, t, ep.instruction, 1))
        prm = HandleScorer(PrmHandle(v, cache))
        for key in keys:
            add(key, "ticks", 1)
        state = copy.deepcopy(rng.bit_generator.state)
        for mode in args.modes:
            r = np.random.default_rng()
            r.bit_generator.state = copy.deepcopy(state)  # the same draws for every expansion
            if mode in REACH:
                res = reach_select(props, prm, expert, mode == "reach_oracle", args.N, r)
                record(add, keys, mode, res, expert, args.N)
                if mode == "reach_prm":
                    for key in keys:
                        rows.setdefault(key, []).append(res.rows)
                continue

            def score(actions, mode=mode):
                rewards, dirs = prm(actions)
                return rewards, (way_to(actions, expert) if mode == "dg_oracle" else dirs)

            cfg = TtsConfig(num_proposals=args.N, num_expansions=3 * args.N,
                            mode="random" if mode == "random" else "dg", expansion_sigma=args.sigma)
            res = rover_select(props, score, cfg, r, condition=prm.condition)
            record(add, keys, mode, res, expert, args.N)
            if mode == "random":
                for key in keys:
                    add(key, "first", float(pose_distance(res.candidates[:1], expert)[0]))
        rng.bit_generator.state = state
    out = {"settings": {**{k: v for k, v in vars(args).items() if k != "out"},
                        "seeds": sorted({int(ep.meta["seed"]) for ep in episodes})}, "results": {}}
    for key, s in sorted(sums.items()):
        n = s.pop("ticks")
        out["results"][key] = {"ticks": int(n), **{k: v / n for k, v in s.items()}}
        if key in rows:
            out["results"][key].update(direction_stats(np.concatenate(rows[key])))
        print(key, json.dumps({k: round(v, 4) if isinstance(v, float) else v
                               for k, v in out["results"][key].items()}), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")


def _cos(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-12)


def direction_stats(rows: np.ndarray) -> dict:
    """From [n, 12] rows (offset to the expert, PRM direction) at proposals 0.1 or more from the expert: median
    cosines in 6-D and in x, y; per pose dimension, the mean |offset| and the share of rows with |offset| >= 0.1
    whose direction has the offset's sign."""
    off, d = rows[:, :6], rows[:, 6:]
    big = np.abs(off) >= 0.1
    agree = (np.sign(off) == np.sign(d)) & big
    return {"prm_dir_cos6_median": float(np.median(_cos(off, d))),
            "prm_dir_cos_xy_median": float(np.median(_cos(off[:, :2], d[:, :2]))),
            "offset_abs_mean": np.abs(off).mean(axis=0).round(4).tolist(),
            "prm_dir_sign_agree": (agree.sum(axis=0) / np.maximum(big.sum(axis=0), 1)).round(4).tolist()}


def record(add, keys, mode, res, expert, N) -> None:
    from rover_drake.verifiers.reference import pose_distance

    d = pose_distance(res.candidates, expert)
    n = len(d) - 3 * N  # the finite proposals come first
    exp = np.arange(len(d)) >= n
    parent_d = d[:n][np.searchsorted(res.parents[:n], res.parents[exp])]
    for key in keys:
        add(key, f"{mode}_best", float(d.min()))
        add(key, f"{mode}_chosen", float(d[res.chosen]))
        add(key, f"{mode}_closer", float(np.mean(d[exp] < parent_d)))


def reach_select(props, prm, expert, oracle_direction: bool, N: int, rng):
    """Algorithm 1 at K = 4N with the cone's sigma at each proposal set to its distance to the expert."""
    from types import SimpleNamespace

    from rover_drake.tts import TtsConfig, expand_proposals
    from rover_drake.tts.gripper import apply_gripper, gripper_vote
    from rover_drake.tts.pool import clip_pose
    from rover_drake.verifiers.reference import pose_distance, way_to

    p = clip_pose(apply_gripper(props, gripper_vote(props)))[0]
    prm.condition(p)
    dirs = way_to(p, expert) if oracle_direction else np.asarray(prm(p)[1], dtype=np.float64)
    reach = pose_distance(p, expert)
    offset = way_to(p, expert) * reach[:, None]
    rows = np.concatenate([offset, dirs], axis=1)[reach >= 0.1]  # [n, 12]: offset to the expert, PRM direction
    alpha = TtsConfig().alpha
    cands = [p] + [expand_proposals(p[j:j + 1], np.array([3]), rng, mode="dg", sigma=float(reach[j]), alpha=alpha,
                                    directions=dirs[j:j + 1])[0] for j in range(len(p))]
    cand = np.concatenate(cands)
    rewards = np.asarray(prm(cand)[0], dtype=np.float64)
    rewards = np.where(np.isfinite(rewards), rewards, -np.inf)
    parents = np.concatenate([np.arange(len(p)), np.repeat(np.arange(len(p)), 3)])
    return SimpleNamespace(candidates=cand, parents=parents, chosen=int(np.argmax(rewards)), rows=rows)


if __name__ == "__main__":
    main()
