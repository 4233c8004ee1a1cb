"""`rover-drake fit-consensus-prior`: the PRM's consensus prior, one weight per task and pose dimension.

    rover-drake fit-consensus-prior --data demos/pick_place_seen demos/push_button_seen demos/stack_bowls_seen \
        --out models/checkpoints/prm_small/consensus_prior.json

At every `stride`-th tick of expert episodes (training seeds: the prior is then measured on validation ones) the
base policy draws N proposals; m is their mean pose as scored (clipped to [-1, 1]), e the PRM's expert-pose
estimate (`PerceptionCache.expert`, read after `condition` where the PRM takes the proposals). Per task,
`fit_prior_weights` finds the share of e that best predicts the expert in each pose dimension, and so the
weights of `ConsensusPrior` (`rover_drake/verifiers/consensus_prior.py`). `rover-drake prm-ranking --consensus-prior
FILE` and `rover-drake eval --consensus-prior FILE` rank under it. Why per dimension: at expert states the
Diffusion Policy's mean is far closer than the PRM's estimate in x, y and the rotations, while in the yaw step of
stack_bowls the two are about as good.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rover_drake.interfaces import POSE_DIM
from rover_drake.tts.rover import clip_pose
from rover_drake.verifiers.consensus_prior import fit_prior_weights, write_prior_file
from rover_drake.verifiers.reference import proposal_mean

from .action_analysis import RecordedExpertNoise, first_actions, policy_observation, recorded_ticks


def estimate_of(prm: Any, cache: Any, proposals: np.ndarray) -> np.ndarray:
    """The PRM's expert-pose estimate [6] at a tick (after `condition` where it takes the proposals)."""
    if getattr(prm, "needs_proposals", False):
        cache = prm.condition(cache, proposals)
    e = getattr(cache, "expert", None)
    if e is None:
        raise ValueError("this PRM has no expert-pose estimate (PrmConfig.lambda_expert = 0 and reward_form not "
                         "'estimate'): a consensus prior blends that estimate with the proposals' mean")
    e = np.asarray(e.float().cpu().numpy() if hasattr(e, "float") else e, dtype=np.float64).reshape(-1)[:POSE_DIM]
    if not np.all(np.isfinite(e)):
        raise ValueError(f"the PRM's expert-pose estimate is not finite: {e.tolist()}")
    return e


def collect_ticks(prm: Any, source: Any, episodes: Sequence[Any], n: int = 8, stride: int = 2, seed: int = 0,
                  progress: bool = False) -> dict[str, dict[str, np.ndarray]]:
    """Per task: {"estimate", "mean", "expert"} [T, 6] at every `stride`-th tick of the episodes."""
    if n < 1 or stride < 1:
        raise ValueError(f"need N >= 1 proposals and a stride >= 1, got N={n}, stride={stride}")
    rng = np.random.default_rng(seed)
    rows: dict[str, dict[str, list]] = {}
    for ep, arrays, t, obs in recorded_ticks(episodes, stride, int(getattr(source, "n_obs_steps", 1)),
                                             "fit-consensus-prior", progress):
        props = clip_pose(first_actions(source, obs, n, rng))[0]  # as rover_select scores them
        cache = prm.pre_encode(policy_observation(arrays, t, ep.instruction, 1))
        r = rows.setdefault(str(ep.meta.get("task", "?")), {"estimate": [], "mean": [], "expert": []})
        r["estimate"].append(estimate_of(prm, cache, props))
        r["mean"].append(proposal_mean(props))
        r["expert"].append(np.clip(obs["expert_action"][:POSE_DIM], -1.0, 1.0))
    if not rows:
        raise ValueError("no ticks to fit on: the episode folders hold no episodes")
    return {task: {k: np.asarray(v) for k, v in r.items()} for task, r in sorted(rows.items())}


def fit_from_ticks(ticks: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, Any]]:
    """Per task: `fit_prior_weights` of its ticks, with their count."""
    return {task: {**fit_prior_weights(r["estimate"], r["mean"], r["expert"]), "ticks": int(len(r["expert"]))}
            for task, r in ticks.items()}


def _shown(path: Path | None) -> str | None:
    """A folder as recorded: relative to the working directory where it lies inside it (so a shipped file names
    `models/checkpoints/...`, not one machine's absolute path)."""
    if path is None:
        return None
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", nargs="+", required=True,
                   help="expert episode folders of the training range (the prior is measured on validation ones)")
    p.add_argument("--proposals", default="dp", help="proposal source: dp (default) or scripted:S")
    p.add_argument("--verifier", "--prm", dest="verifier", default=None,
                   help="the PRM checkpoint folder the prior is fitted for (default: the shipped PRM)")
    p.add_argument("--policy-checkpoint", default=None, help="Diffusion Policy folder for `dp` (default: shipped)")
    p.add_argument("--N", type=int, default=8, help="proposals per tick")
    p.add_argument("--stride", type=int, default=2, help="use every stride-th tick")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dtype", default="fp32", help="PRM dtype: fp32 (default), auto, bf16")
    p.add_argument("--out", required=True, help="the prior file to write (JSON)")


def run(args: argparse.Namespace) -> int:
    import torch

    from rover_drake.checkpoints import weights_sha256
    from rover_drake.data import EpisodeDataset
    from rover_drake.rollout.settings import LoopSettings, dp_checkpoint, make_policy
    from rover_drake.verifiers.factory import load_verifier, resolve_spec

    from .ranking_share import parse_source

    torch.set_num_threads(1)
    kind, noise = parse_source(args.proposals)
    prm_path = resolve_spec(args.verifier or "prm")[1]
    if prm_path is None:
        raise FileNotFoundError("no PRM checkpoint: pass --verifier FOLDER (config.json + model.safetensors)")
    prm = load_verifier(str(prm_path), dtype=args.dtype, kinds=("prm",))[0]  # a consensus prior is for PRMs
    episodes = [ep for folder in args.data for ep in EpisodeDataset(folder)]
    policy_folder = None
    if kind == "dp":
        settings = LoopSettings(policy="dp", policy_checkpoint=args.policy_checkpoint)
        source, _ = make_policy(settings, None)
        policy_folder = dp_checkpoint(settings)
    else:
        source = RecordedExpertNoise(noise)
    fits = fit_from_ticks(collect_ticks(prm, source, episodes, n=args.N, stride=args.stride, seed=args.seed,
                                        progress=True))
    facts = {
        "prm": _shown(prm_path), "prm_weights_sha256": weights_sha256(prm_path),
        "proposals": args.proposals,
        "policy_checkpoint": _shown(policy_folder),
        "policy_weights_sha256": weights_sha256(policy_folder) if policy_folder else None,
        "N": args.N, "stride": args.stride, "seed": args.seed, "data": [str(d) for d in args.data],
        "seeds": sorted({int(ep.meta["seed"]) for ep in episodes}),
        "fit": {task: {k: v for k, v in f.items() if k != "weights"} for task, f in fits.items()},
    }
    out = write_prior_file(args.out, {task: f["weights"] for task, f in fits.items()}, **facts)
    for task, f in fits.items():
        print(f"{task:>12}: weights " + " ".join(f"{w:.3g}" for w in f["weights"]) + "  (share of the PRM's "
              "estimate " + " ".join(f"{b:.2f}" for b in f["blend"]) + f"; {f['ticks']} ticks)")
    print(f"wrote {out}")
    return 0
