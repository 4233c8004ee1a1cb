"""`rover-drake prm-ranking`: how much of the oracle's gain the PRM's argmax captures on policy-like candidate sets.

    rover-drake prm-ranking --data demos_val/pick_place_seen demos_val/push_button_seen demos_val/stack_bowls_seen \
        --proposals scripted:0.1 scripted:0.45 dp --out runs/prm_ranking

The validation metrics of `train-prm` use anchor tuples at sigma_base; RoVer ranks something else: the base
policy's proposals and their expansions. At every `stride`-th tick of held-out expert episodes:

- draw N proposals (default 8) from a source: `scripted:s` is the recorded expert action plus N(0, s^2) pose
  noise (clipped), `dp` the Diffusion Policy's first actions from the recorded observation and its history;
- expand each by E Gaussian candidates (default 3, sigma 0.1): Algorithm 1's random-expansion set, built by
  `rover_select` itself (voted gripper, clipping), so these are the candidates the loop would score;
- with d a candidate's 6-D pose distance to the expert action, d_base the first proposal's (what the base executes)
  and d_oracle the nearest candidate's, the **share of the oracle's gain** of a rule that picks candidate c is
  sum(d_base - d_c) / sum(d_base - d_oracle) over the ticks (a ratio of sums: ticks where the first proposal is
  already the nearest weigh nothing instead of dividing by zero). 1 is the oracle, 0 the base, < 0 worse than
  the base.

Two rules are compared on the same candidates: the PRM's argmax and `consensus`, the candidate nearest to the mean
of the N proposals, which needs no verifier. `--reference-noise S` adds a yardstick, `estimate@S`: the candidate
nearest to the expert action plus N(0, S^2 I6) pose noise, i.e. a verifier that locates the expert to within S per
dimension, without bias. How small S must be for it to beat consensus is how precise a verifier must be here.
Also reported: how often each rule picks the oracle's candidate, the mean per-tick Spearman correlation between
the PRM's reward and closeness to the expert, and per rule (and for the first proposal, `first`) how far its pick
**follows the expert's translation**: per dim x, y, z the least-squares slope of the pick's command on the
expert's over the ticks (1 = it follows, 0 = it ignores it). A verifier that ranks by distance to a shrunk
estimate picks candidates that move too little; in closed loop an expert scaled by 0.25 in translation lost the
whole of the expert's gain. Written: `ranking.json` and `ranking.png`.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from rover_drake.interfaces import POSE_DIM
from rover_drake.stats import spearman
from rover_drake.verifiers.consensus_prior import prior_arg
from rover_drake.verifiers.reference import pose_distance, proposal_mean

from .action_analysis import RecordedExpertNoise, first_actions, policy_observation, recorded_ticks

RULES = ("prm", "consensus")


def pick_consensus(candidates: np.ndarray, num_proposals: int) -> int:
    """The candidate nearest (6-D pose) to the mean of the first `num_proposals` rows, the proposals."""
    c = np.asarray(candidates, dtype=np.float64)
    return int(np.argmin(pose_distance(c, proposal_mean(c[:num_proposals]))))


def reference_rule(noise: float) -> str:
    return f"estimate@{noise:g}"


@dataclass
class ShareTally:
    """Running sums for one (source, task): per-rule gains over the base and the oracle's gain."""

    rules: tuple[str, ...] = RULES
    ticks: int = 0
    oracle_gain: float = 0.0
    gain: dict[str, float] = field(default_factory=dict)
    top1: dict[str, int] = field(default_factory=dict)
    rho: list[float] = field(default_factory=list)
    # per rule (and "first"): sums over ticks of the pick's and the expert's translation, [4, 3]: x, p, x^2, x p
    follow: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for r in self.rules:
            self.gain.setdefault(r, 0.0)
            self.top1.setdefault(r, 0)
        for r in ("first", *self.rules):
            self.follow.setdefault(r, np.zeros((4, 3)))

    def add(self, candidates: np.ndarray, rewards: np.ndarray, expert: np.ndarray, num_proposals: int,
            other_picks: dict[str, int] | None = None) -> None:
        """One tick: candidates [K, 7] (the proposals first), the PRM's rewards [K], the expert action [7];
        `other_picks`: the candidate index of each further rule in `rules`."""
        d = pose_distance(candidates, expert)
        picks = {"prm": int(np.argmax(rewards)), "consensus": pick_consensus(candidates, num_proposals),
                 **(other_picks or {})}
        best = float(d.min())
        self.ticks += 1
        self.oracle_gain += float(d[0]) - best
        for rule, c in picks.items():
            self.gain[rule] += float(d[0]) - float(d[c])
            self.top1[rule] += int(d[c] <= best + 1e-12)
        self.rho.append(spearman(np.asarray(rewards, dtype=np.float64), -d))
        x = np.clip(np.asarray(expert, dtype=np.float64)[:3], -1.0, 1.0)  # as executed
        translations = np.asarray(candidates, dtype=np.float64)[:, :3]
        for rule, c in (("first", 0), *picks.items()):
            p = translations[c]
            self.follow[rule] += np.stack([x, p, x * x, x * p])

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"ticks": self.ticks, "oracle_gain_per_tick": self.oracle_gain / max(self.ticks, 1)}
        for rule in self.rules:
            out[f"{rule}_share"] = self.gain[rule] / self.oracle_gain if self.oracle_gain > 0 else float("nan")
            out[f"{rule}_top1"] = self.top1[rule] / max(self.ticks, 1)
        rho = np.asarray(self.rho, dtype=np.float64)
        out["prm_spearman"] = float(np.nanmean(rho)) if np.isfinite(rho).any() else float("nan")
        n = max(self.ticks, 1)
        for rule, (sx, sp, sxx, sxp) in self.follow.items():
            var = sxx - sx * sx / n
            slope = np.where(var > 1e-12, (sxp - sx * sp / n) / np.maximum(var, 1e-12), np.nan)
            out[f"{rule}_follow"] = [float(v) for v in slope]  # x, y, z
        return out


def measure(prm: Any, source: Any, episodes: Sequence[Any], n: int = 8, expansions: int = 3, sigma: float = 0.1,
            stride: int = 2, seed: int = 0, progress: bool = False, label: str = "",
            reference_noise: Sequence[float] = ()) -> dict[str, dict]:
    """Per task (and "all"): the rules' shares of the oracle's gain on `source`'s proposals (the PRM's argmax,
    consensus, and an `estimate@S` yardstick per `reference_noise` S).

    `prm` has the PRM interface (`pre_encode(obs)`, `score(cache, actions) -> (rewards, directions)`), or is a
    mapping from each episode's task to such a scorer (a locator verifier is bound to a task); `source` the
    base-policy protocol (`predict_action(obs, n, rng)`, `n_obs_steps`)."""
    from rover_drake.systems.values import HandleScorer, PrmHandle
    from rover_drake.tts import TtsConfig, rover_select

    config = TtsConfig(num_proposals=n, num_expansions=n * expansions, mode="random", expansion_sigma=sigma)
    rng = np.random.default_rng(seed)
    ref_rng = np.random.default_rng([seed, 1])  # its own stream: the other rules' candidates stay as they were
    refs = [float(s) for s in reference_noise]
    if not all(np.isfinite(s) and s >= 0 for s in refs):
        raise ValueError(f"reference noise must be finite and >= 0, got {list(reference_noise)}")
    rules = RULES + tuple(reference_rule(s) for s in refs)
    tallies: dict[str, ShareTally] = {}
    for ep, arrays, t, obs in recorded_ticks(episodes, stride, int(getattr(source, "n_obs_steps", 1)),
                                             f"prm-ranking {label}", progress):
        task = str(ep.meta.get("task", "?"))
        verifier = prm_for_task(prm, task)
        expert = obs["expert_action"]
        props = first_actions(source, obs, n, rng)
        cache = verifier.pre_encode(policy_observation(arrays, t, ep.instruction, 1))
        scorer = HandleScorer(PrmHandle(verifier, cache))
        res = rover_select(props, scorer, config, rng, condition=scorer.condition)
        target = np.clip(expert[:POSE_DIM], -1.0, 1.0)
        others = {reference_rule(s): int(np.argmin(np.linalg.norm(
            res.candidates[:, :POSE_DIM] - (target + s * ref_rng.standard_normal(POSE_DIM)), axis=1)))
            for s in refs}
        for key in (task, "all"):
            tallies.setdefault(key, ShareTally(rules)).add(res.candidates, res.rewards, expert, n, others)
    if not tallies:
        raise ValueError("no ticks to measure: the episode folders hold no episodes")
    return {k: tallies[k].summary() for k in sorted(tallies, key=lambda k: (k == "all", k))}


def prm_for_task(prm: Any, task: str) -> Any:
    """The scorer of `task`: `prm` itself, or its entry where it maps tasks to scorers."""
    if not isinstance(prm, Mapping):
        return prm
    if task not in prm:
        raise ValueError(f"no verifier for task {task!r} (the episodes' meta.json); have {sorted(prm)}")
    return prm[task]


def parse_source(spec: str) -> tuple[str, float | None]:
    """`scripted:S` (pose noise S > 0) or `dp` -> (kind, noise)."""
    if spec == "dp":
        return "dp", None
    kind, _, value = spec.partition(":")
    try:
        noise = float(value)
    except ValueError:
        noise = float("nan")
    if kind != "scripted" or not np.isfinite(noise) or noise <= 0:
        raise ValueError(f"proposal source {spec!r}: expected 'dp' or 'scripted:S' with a pose noise S > 0, "
                         "e.g. scripted:0.45")
    return kind, noise


def write_plot(report: dict[str, dict[str, dict]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sources = list(report)
    tasks = list(next(iter(report.values())))
    fig, axes = plt.subplots(1, len(sources), figsize=(4.2 * len(sources), 3.6), squeeze=False)
    x = np.arange(len(tasks))
    for ax, src in zip(axes[0], sources):
        for k, (rule, color) in enumerate((("prm", "tab:blue"), ("consensus", "tab:gray"))):
            vals = [report[src][t][f"{rule}_share"] for t in tasks]
            ax.bar(x + (k - 0.5) * 0.38, vals, 0.38, color=color, label=rule)
        ax.axhline(0, color="k", lw=0.6)
        ax.axhline(1, color="k", lw=0.6, ls=":")
        ax.set_xticks(x, tasks, rotation=20, fontsize=8)
        ax.set_title(f"proposals: {src}", fontsize=10)
        ax.set_ylabel("share of the oracle's gain")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", nargs="+", required=True, help="held-out expert episode folders (validation seeds)")
    p.add_argument("--proposals", nargs="+", default=["scripted:0.1", "scripted:0.45"],
                   help="proposal sources: scripted:S (expert + N(0, S^2) pose noise) and/or dp")
    p.add_argument("--verifier", "--prm", dest="verifier", default=None,
                   help="verifier checkpoint folder, a PRM's or a locator verifier's (default: the shipped PRM)")
    p.add_argument("--policy-checkpoint", default=None, help="Diffusion Policy folder for `dp` (default: shipped)")
    p.add_argument("--N", type=int, default=8, help="proposals per tick")
    p.add_argument("--expansions", type=int, default=3, help="Gaussian candidates per proposal")
    p.add_argument("--sigma", type=float, default=0.1, help="expansion sigma (normalized action units)")
    p.add_argument("--stride", type=int, default=2, help="measure every stride-th tick")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dtype", default="auto", help="PRM scoring dtype: auto, fp32, bf16")
    p.add_argument("--consensus-prior", type=prior_arg, default=0.0, metavar="W|FILE",
                   help="rank by the PRM under a consensus prior of this weight, or of a prior file's weights per "
                        "task and pose dimension (rover_drake/verifiers/consensus_prior.py)")
    p.add_argument("--reference-noise", type=float, nargs="*", default=[],
                   help="yardsticks estimate@S: the candidate nearest the expert plus N(0, S^2) pose noise")
    p.add_argument("--out", required=True)


def run(args: argparse.Namespace) -> int:
    import torch

    from rover_drake.data import EpisodeDataset
    from rover_drake.verifiers.factory import bound_to, load_verifier, resolve_spec

    torch.set_num_threads(1)
    sources = [(spec, *parse_source(spec)) for spec in args.proposals]
    if args.N < 1 or args.expansions < 0 or not np.isfinite(args.sigma) or args.sigma < 0:
        raise ValueError(f"--N must be >= 1, --expansions >= 0 and --sigma >= 0, got {args.N}, {args.expansions}, "
                         f"{args.sigma}")
    prm_path = resolve_spec(args.verifier or "prm")[1]
    if prm_path is None:
        raise FileNotFoundError("no PRM checkpoint: pass --verifier FOLDER (config.json + model.safetensors)")
    episodes = [ep for folder in args.data for ep in EpisodeDataset(folder)]

    def load(task: str | None = None):
        return load_verifier(str(prm_path), task=task, dtype=args.dtype, consensus_prior=args.consensus_prior,
                             kinds=("prm", "locator"))[0]

    if "task" in bound_to(str(prm_path), args.consensus_prior):  # one verifier per task
        prm = {t: load(t) for t in sorted({str(ep.meta.get("task", "?")) for ep in episodes})}
    else:
        prm = load()
    report: dict[str, Any] = {}
    for spec, kind, noise in sources:
        if kind == "dp":
            from rover_drake.rollout.settings import LoopSettings, make_policy

            source, _ = make_policy(LoopSettings(policy="dp", policy_checkpoint=args.policy_checkpoint), None)
        else:
            source = RecordedExpertNoise(noise)
        report[spec] = measure(prm, source, episodes, n=args.N, expansions=args.expansions, sigma=args.sigma,
                               stride=args.stride, seed=args.seed, progress=True, label=spec,
                               reference_noise=args.reference_noise)
        for task, m in report[spec].items():
            refs = "".join(f", {reference_rule(s)} {m[reference_rule(s) + '_share']:+.0%}"
                           for s in args.reference_noise)
            follow = ", ".join(f"{r} " + "/".join(f"{v:.2f}" for v in m[f"{r}_follow"])
                               for r in ("prm", "consensus", "first"))
            print(f"{spec:>14} {task:>12}: PRM {m['prm_share']:+.0%} of the oracle's gain, consensus "
                  f"{m['consensus_share']:+.0%}{refs}; top-1 {m['prm_top1']:.0%} vs {m['consensus_top1']:.0%}; "
                  f"Spearman {m['prm_spearman']:.2f} ({m['ticks']} ticks); follows the expert's x/y/z: {follow}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"verifier": str(prm_path), "consensus_prior": args.consensus_prior,
            "policy_checkpoint": args.policy_checkpoint, "N": args.N,
            "reference_noise": list(args.reference_noise),
            "expansions_per_proposal": args.expansions, "sigma": args.sigma, "stride": args.stride,
            "seed": args.seed, "data": [str(d) for d in args.data],
            "seeds": sorted({int(ep.meta["seed"]) for ep in episodes})}
    (out / "ranking.json").write_text(json.dumps({"settings": meta, "results": report}, indent=1) + "\n")
    write_plot(report, out / "ranking.png")
    print(f"wrote {out / 'ranking.json'} and {out / 'ranking.png'}")
    return 0
