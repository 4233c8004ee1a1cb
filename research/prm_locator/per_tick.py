"""Per tick, several verifiers on the same DP proposals and the same random-expansion candidates.

    python research/prm_locator/per_tick.py --data V/pick_place_unseen_position_52100 ... \
        --verifier RUN/final --verifier models/checkpoints/locator --out OUT.json

Per task, per task/condition and over all, at every `stride`-th tick of the recorded (validation) episodes, the shipped DP draws N proposals from the recorded
observation; `rover_select` expands them (random, sigma 0.1), and each verifier ranks the same candidates
(`prm-ranking`'s share of the oracle's gain, `rover_drake.eval.ranking_share.ShareTally`). Also, per verifier,
the median cosine of its x, y direction at each proposal with the expert's x, y offset from that proposal (where
that offset is at least `--min-offset`), and its mean over tasks. Per task and "all".
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import numpy as np


def main() -> None:
    import torch

    from rover_drake.data import EpisodeDataset
    from rover_drake.eval.action_analysis import first_actions, policy_observation, recorded_ticks
    from rover_drake.eval.ranking_share import ShareTally
    from rover_drake.interfaces import POSE_DIM
    from rover_drake.rollout.settings import LoopSettings, make_policy
    from rover_drake.systems.values import HandleScorer, PrmHandle
    from rover_drake.tts import TtsConfig, rover_select
    from rover_drake.verifiers.factory import bound_to, load_verifier

    ap = argparse.ArgumentParser()
    ap.add_argument("--data", nargs="+", required=True)
    ap.add_argument("--verifier", action="append", required=True)
    ap.add_argument("--N", type=int, default=8)
    ap.add_argument("--expansions", type=int, default=3)
    ap.add_argument("--sigma", type=float, default=0.1)
    ap.add_argument("--stride", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--min-offset", type=float, default=0.1)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    torch.set_num_threads(1)

    episodes = [ep for folder in args.data for ep in EpisodeDataset(folder)]
    tasks = sorted({str(ep.meta["task"]) for ep in episodes})
    verifiers = {}
    for spec in args.verifier:
        if "task" in bound_to(spec, 0.0):
            verifiers[spec] = {t: load_verifier(spec, task=t, kinds=("prm", "locator"))[0] for t in tasks}
        else:
            v = load_verifier(spec, kinds=("prm", "locator"))[0]
            verifiers[spec] = {t: v for t in tasks}
    source, _ = make_policy(LoopSettings(policy="dp"), None)
    config = TtsConfig(num_proposals=args.N, num_expansions=args.N * args.expansions, mode="random",
                       expansion_sigma=args.sigma)
    rng = np.random.default_rng(args.seed)
    tallies: dict[str, dict[str, ShareTally]] = {s: {} for s in verifiers}
    cosines: dict[str, dict[str, list]] = {s: {} for s in verifiers}
    n_obs = int(getattr(source, "n_obs_steps", 1))
    for ep, arrays, t, obs in recorded_ticks(episodes, args.stride, n_obs, "per-tick", True):
        task = str(ep.meta["task"])
        keys = (task, f"{task}/{ep.meta.get('condition', '?')}", "all")
        expert = obs["expert_action"]
        props = first_actions(source, obs, args.N, rng)
        state = copy.deepcopy(rng.bit_generator.state)
        pobs = policy_observation(arrays, t, ep.instruction, 1)
        offset = np.clip(expert[:2], -1, 1)[None] - props[:, :2]
        keep = np.linalg.norm(offset, axis=1) >= args.min_offset
        for spec, by_task in verifiers.items():
            v = by_task[task]
            cache = v.pre_encode(pobs)
            scorer = HandleScorer(PrmHandle(v, cache))
            r = np.random.default_rng()
            r.bit_generator.state = copy.deepcopy(state)  # the same candidates for every verifier
            res = rover_select(props, scorer, config, r, condition=scorer.condition)
            for key in keys:
                tallies[spec].setdefault(key, ShareTally()).add(res.candidates, res.rewards, expert, args.N)
            cond = v.condition(cache, props) if callable(getattr(v, "condition", None)) else cache
            _, dirs = v.score(cond, props)
            dirs = np.asarray(dirs.cpu() if hasattr(dirs, "cpu") else dirs, dtype=np.float64)[:, :2]
            num = (dirs * offset).sum(1)
            den = np.linalg.norm(dirs, axis=1) * np.linalg.norm(offset, axis=1)
            cos = (num / np.maximum(den, 1e-12))[keep]
            for key in keys:
                cosines[spec].setdefault(key, []).extend(cos.tolist())
        rng.bit_generator.state = state
    out = {"settings": {**{k: v for k, v in vars(args).items() if k != "out"},
                        "seeds": sorted({int(ep.meta["seed"]) for ep in episodes})}, "results": {}}
    for spec in verifiers:
        rows = {}
        for key, tally in tallies[spec].items():
            m = tally.summary()
            c = np.asarray(cosines[spec].get(key, []))
            rows[key] = {"ticks": m["ticks"], "share": m["prm_share"], "consensus_share": m["consensus_share"],
                         "top1": m["prm_top1"], "spearman": m["prm_spearman"],
                         "median_cos_xy": float(np.median(c)) if len(c) else float("nan"), "cos_n": int(len(c))}
            print(f"{spec} {key}: " + ", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}"
                                                for k, v in rows[key].items()), flush=True)
        out["results"][spec] = rows
    args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
