"""`rover-drake analyze-actions`: the policy-expert action gap of the paper's Appendix A.2, on our own policy.

    rover-drake analyze-actions --policy dp --data demos_val/pick_place_seen demos_val/push_button_seen \
        demos_val/stack_bowls_seen --N 8 --out runs/action_analysis

At every `stride`-th tick of held-out expert episodes (validation seeds), the base policy draws N proposals from the
recorded observation (with its observation history, as PolicySystem would give it) and each proposal's first
action is compared with the expert's action at that tick. Deviations are in normalized action units (1 = 2 cm of
translation or 0.1 rad of rotation per tick). Written: `analysis.json` (per-dimension mean / std / median of the
deviation, the translation and 6-D gap distributions with tails, a recommended sigma_base) and three PNGs
(per-dimension histograms; the 3-D translation scatter with its three projections; the gap distribution).

With `--instruction-swap` it also asks whether the policy listens: at the same ticks, with the same noise draws,
the gap under the episode's own instruction and under another episode's (same task, other words) are compared.
`instruction_gain` = mean 6-D gap (other) / mean 6-D gap (own) per task: 1.0 when the instruction is ignored;
`instruction_gain_first_tick` the same at each episode's first tick, where the arm is still at home and only the
words say which object is meant (later the policy's own motion says it too).

The recommendation keeps the paper's ratio: it set sigma_base = 0.1 against a median translation gap of 0.17
(Appendix A.2), i.e. sigma_base = 0.59 x the median gap, "smaller than the median ... keeps most pairs on-manifold".
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from rover_drake.interfaces import CAMERAS, OBS_INSTRUCTION, OBS_STATE, OBS_TIME, POSE_DIM
from rover_drake.policies.base import as_chunks

PAPER_SIGMA_BASE = 0.1
PAPER_MEDIAN_GAP = 0.17  # the paper's median translation gap (Appendix A.2)
DIM_NAMES = ("dx", "dy", "dz", "drx", "dry", "drz")


class RecordedExpertNoise:
    """The scripted noisy policy on recorded episodes: the recorded expert action plus N(0, pose_noise^2) pose
    noise, clipped like ScriptedNoisyPolicy (whose expert needs live object poses that episodes do not store)."""

    frame, chunk_length, n_obs_steps = "world", 1, 1

    def __init__(self, pose_noise: float):
        self.pose_noise = float(pose_noise)

    def predict_action(self, obs: dict, n: int, rng: np.random.Generator) -> np.ndarray:
        a = np.repeat(np.asarray(obs["expert_action"], dtype=np.float64)[None], n, axis=0)
        a[:, :POSE_DIM] = np.clip(a[:, :POSE_DIM] + rng.normal(0.0, self.pose_noise, (n, POSE_DIM)), -1.0, 1.0)
        return a


def policy_observation(arrays: dict, t: int, instruction: str, n_obs_steps: int) -> dict:
    """The observation at tick t of a recorded episode, stacked over the last `n_obs_steps` ticks (oldest first,
    the first tick repeated at the start) when the policy wants a history, as PolicySystem gives it."""
    obs: dict[str, Any] = {OBS_INSTRUCTION: instruction, OBS_TIME: float(arrays["time"][t])}
    if n_obs_steps > 1:
        ticks = [max(t - k, 0) for k in range(n_obs_steps - 1, -1, -1)]
        for key in (*CAMERAS, OBS_STATE):
            obs[key] = arrays[key][ticks]
    else:
        for key in (*CAMERAS, OBS_STATE):
            obs[key] = arrays[key][t]
    return obs


def first_actions(policy: Any, obs: dict, n: int, rng: np.random.Generator) -> np.ndarray:
    """The first action of each of the policy's n proposals at `obs`: float64 `[n, 7]` (shape checked)."""
    return as_chunks(policy.predict_action(obs, n, rng), n, int(getattr(policy, "chunk_length", 1)))[:, 0, :]


def recorded_ticks(episodes: Sequence[Any], stride: int, n_obs_steps: int, desc: str = "",
                   progress: bool = False) -> Iterator[tuple[Any, dict, int, dict]]:
    """(episode, its arrays, t, the policy's observation at t with `expert_action`) at every `stride`-th tick, in
    order, with a progress bar when asked."""
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=sum(len(range(0, len(ep), stride)) for ep in episodes), desc=desc, unit="tick")
    for ep in episodes:
        arrays = ep.arrays()
        for t in range(0, len(ep), stride):
            obs = policy_observation(arrays, t, ep.instruction, n_obs_steps)
            obs["expert_action"] = np.asarray(arrays["action"][t], dtype=np.float64)  # read only by RecordedExpertNoise
            yield ep, arrays, t, obs
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()


def collect_deviations(policy: Any, episodes: Sequence[Any], n: int = 8, stride: int = 2, seed: int = 0,
                       progress: bool = False) -> dict[str, np.ndarray]:
    """Per-proposal deviations [P, 6] (first action of each proposal minus the expert's) and their task labels."""
    rng = np.random.default_rng(seed)
    devs, tasks = [], []
    for ep, arrays, t, obs in recorded_ticks(episodes, stride, int(getattr(policy, "n_obs_steps", 1)),
                                             "analyze-actions", progress):
        first = first_actions(policy, obs, n, rng)
        devs.append(first[:, :POSE_DIM] - arrays["action"][t][:POSE_DIM])
        tasks += [ep.meta.get("task", "?")] * len(first)
    if not devs:
        raise ValueError("no ticks to analyze: the episode folders hold no episodes")
    return {"deviation": np.concatenate(devs), "task": np.asarray(tasks)}


def instruction_gain(policy: Any, episodes: Sequence[Any], n: int = 8, stride: int = 2, seed: int = 0,
                     progress: bool = False) -> dict[str, dict]:
    """Per task: the mean 6-D gap of the proposals' first actions to the expert's under the episode's own
    instruction and under the next episode's of the same task that differs, and their ratio (`gain`). Both
    instructions get the same noise draws at a tick, so a policy that ignores the instruction scores exactly 1."""
    steps = int(getattr(policy, "n_obs_steps", 1))
    by_task: dict[str, list] = {}
    for ep in episodes:
        by_task.setdefault(ep.meta.get("task", "?"), []).append(ep)
    out, bar = {}, None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=sum(len(range(0, len(ep), stride)) for ep in episodes), desc="instruction swap",
                   unit="tick")
    for task, eps in by_task.items():
        own, other, firsts = [], [], []
        for i, ep in enumerate(eps):
            alt = next((e.instruction for e in eps[i + 1:] + eps[:i] if e.instruction != ep.instruction), None)
            if alt is None:
                raise ValueError(f"instruction swap: every {task} episode has the instruction {ep.instruction!r}; "
                                 "it needs episodes with different instructions")
            arrays = ep.arrays()
            for t in range(0, len(ep), stride):
                expert = arrays["action"][t][:POSE_DIM]
                draw = (seed, ep.index, t)
                for text, gaps in ((ep.instruction, own), (alt, other)):
                    obs = policy_observation(arrays, t, text, steps)
                    obs["expert_action"] = arrays["action"][t]
                    act = first_actions(policy, obs, n, np.random.default_rng(draw))
                    gaps.append(np.linalg.norm(act[:, :POSE_DIM] - expert, axis=1).mean())
                if t == 0:
                    firsts.append(len(own) - 1)
                if bar is not None:
                    bar.update(1)
        out[task] = {"ticks": len(own)}
        for suffix, rows in (("", slice(None)), ("_first_tick", firsts)):
            a, b = np.asarray(own)[rows].mean(), np.asarray(other)[rows].mean()
            out[task].update({f"gap_own{suffix}": float(a), f"gap_other{suffix}": float(b),
                              f"instruction_gain{suffix}": float(b / max(a, 1e-12))})
    if bar is not None:
        bar.close()
    return out


def _stats(x: np.ndarray) -> dict:
    q = np.quantile(x, [0.5, 0.9, 0.99])
    return {"mean": float(x.mean()), "median": float(q[0]), "p90": float(q[1]), "p99": float(q[2]),
            "min": float(x.min()), "max": float(x.max())}


def summarize(deviation: np.ndarray, tasks: np.ndarray | None = None) -> dict:
    """Per-dimension statistics, the translation and 6-D gap distributions, the recommended sigma_base."""
    d = np.asarray(deviation, dtype=np.float64)
    per_dim = {name: {"mean": float(d[:, i].mean()), "std": float(d[:, i].std()), "median": float(np.median(d[:, i]))}
               for i, name in enumerate(DIM_NAMES)}
    gap_xyz = np.linalg.norm(d[:, :3], axis=1)
    gap_6d = np.linalg.norm(d, axis=1)
    rec = PAPER_SIGMA_BASE / PAPER_MEDIAN_GAP * float(np.median(gap_xyz))
    out = {"proposals": int(len(d)), "per_dimension": per_dim, "gap_xyz": _stats(gap_xyz), "gap_6d": _stats(gap_6d),
           "recommended_sigma_base": round(rec, 4),
           "rule": f"sigma_base = {PAPER_SIGMA_BASE}/{PAPER_MEDIAN_GAP} x median translation gap (the paper's ratio)",
           "sigma_base_0.1_holds": bool(PAPER_SIGMA_BASE < float(np.median(gap_xyz)))}
    if tasks is not None:
        out["per_task_gap_xyz_median"] = {t: float(np.median(gap_xyz[tasks == t])) for t in sorted(set(tasks))}
    return out


def write_plots(deviation: np.ndarray, out: Path, title: str) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = np.asarray(deviation)
    paths = []
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5))
    for i, ax in enumerate(axes.flat):
        ax.hist(d[:, i], bins=60, color="tab:blue", alpha=0.8)
        ax.axvline(0, color="k", lw=0.8)
        ax.set_title(f"{DIM_NAMES[i]}: mean {d[:, i].mean():+.3f}, std {d[:, i].std():.3f}", fontsize=9)
    fig.suptitle(f"{title}: policy - expert, per dimension (normalized action units)")
    fig.tight_layout()
    paths.append(out / "deviation_histograms.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig = plt.figure(figsize=(12, 3.6))
    ax = fig.add_subplot(1, 4, 1, projection="3d")
    ax.scatter(d[:, 0], d[:, 1], d[:, 2], s=2, alpha=0.3)
    ax.set_xlabel("dx"), ax.set_ylabel("dy"), ax.set_zlabel("dz")
    ax.set_title("translation deviation", fontsize=9)
    for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        ax2 = fig.add_subplot(1, 4, k + 2)
        ax2.scatter(d[:, i], d[:, j], s=2, alpha=0.3)
        ax2.set_xlabel(DIM_NAMES[i]), ax2.set_ylabel(DIM_NAMES[j])
        ax2.axhline(0, color="k", lw=0.5), ax2.axvline(0, color="k", lw=0.5)
        ax2.set_aspect("equal", adjustable="datalim")
    fig.suptitle(f"{title}: 3-D translation deviations and projections")
    fig.tight_layout()
    paths.append(out / "deviation_scatter.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    gap = np.linalg.norm(d[:, :3], axis=1)
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    ax.hist(gap, bins=80, color="tab:orange")
    med = float(np.median(gap))
    ax.axvline(med, color="k", ls="--", label=f"median {med:.3f}")
    ax.axvline(PAPER_SIGMA_BASE, color="tab:green", ls=":", label=f"sigma_base {PAPER_SIGMA_BASE}")
    ax.set_xlabel("||policy - expert|| over dx, dy, dz")
    ax.legend(fontsize=8)
    ax.set_title(f"{title}: translation gap", fontsize=10)
    fig.tight_layout()
    paths.append(out / "gap_distribution.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def analyze(policy: Any, data: Sequence[str | Path], out: str | Path, n: int = 8, stride: int = 2, seed: int = 0,
            label: str = "policy", progress: bool = True, instruction_swap: bool = False) -> dict:
    """Runs the analysis on the episodes under `data` and writes analysis.json and the PNGs into `out`."""
    from rover_drake.data import EpisodeDataset

    episodes = [ep for folder in data for ep in EpisodeDataset(folder)]
    dev = collect_deviations(policy, episodes, n=n, stride=stride, seed=seed, progress=progress)
    report = summarize(dev["deviation"], dev["task"])
    report.update({"policy": label, "N": n, "stride": stride, "episodes": len(episodes),
                   "data": [str(d) for d in data],
                   "seeds": sorted({int(ep.meta["seed"]) for ep in episodes})})
    if instruction_swap:
        report["instruction_swap"] = instruction_gain(policy, episodes, n=n, stride=stride, seed=seed,
                                                      progress=progress)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "analysis.json").write_text(json.dumps(report, indent=1) + "\n")
    report["plots"] = [str(p) for p in write_plots(dev["deviation"], out, label)]
    return report


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", choices=("dp", "scripted"), default="dp")
    p.add_argument("--policy-checkpoint", default=None, help="a Diffusion Policy folder (default: the shipped one)")
    p.add_argument("--pose-noise", type=float, default=0.45, help="the scripted policy's pose-noise std")
    p.add_argument("--data", nargs="+", required=True, help="held-out expert episode folders (validation seeds)")
    p.add_argument("--N", type=int, default=8, help="proposals per tick")
    p.add_argument("--stride", type=int, default=2, help="analyze every stride-th tick")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--instruction-swap", action="store_true",
                   help="also measure whether the policy listens: its gap under another episode's instruction "
                        "over its gap under its own (1.0: the instruction is ignored)")
    p.add_argument("--out", required=True)


def run(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(1)
    if args.policy == "dp":
        from rover_drake.rollout.settings import LoopSettings, make_policy

        policy, label = make_policy(LoopSettings(policy="dp", policy_checkpoint=args.policy_checkpoint), None)
        label = "Diffusion Policy"
    else:
        policy, label = RecordedExpertNoise(args.pose_noise), f"scripted (pose noise {args.pose_noise})"
    r = analyze(policy, args.data, args.out, n=args.N, stride=args.stride, seed=args.seed, label=label,
                instruction_swap=args.instruction_swap)
    g = r["gap_xyz"]
    print(f"{label}: {r['proposals']} proposals; translation gap mean {g['mean']:.3f}, median {g['median']:.3f}, "
          f"p90 {g['p90']:.3f}; recommended sigma_base {r['recommended_sigma_base']} "
          f"(0.1 below the median: {r['sigma_base_0.1_holds']}); wrote {args.out}")
    for task, g in r.get("instruction_swap", {}).items():
        print(f"  {task}: gap {g['gap_own']:.3f} with its instruction, {g['gap_other']:.3f} with another's: "
              f"instruction gain {g['instruction_gain']:.3f}; at the first tick "
              f"{g['gap_own_first_tick']:.3f} and {g['gap_other_first_tick']:.3f}, gain "
              f"{g['instruction_gain_first_tick']:.3f}")
    return 0
