"""`rover-drake prm-proposals`: record a base policy's proposals at every tick of expert demonstrations.

    rover-drake prm-proposals --data demos/pick_place_seen --policy-checkpoint runs/dp/last --out props/pick_place_seen
    rover-drake train-prm --data demos/pick_place_seen ... --proposals props/pick_place_seen ... \\
        --set policy_tuple_fraction=0.5

At tick t of each episode the policy sees the recorded observation and its history (as in `prm-ranking`) and
draws N proposals; their first actions, all carrying the voted gripper (Algorithm 1), are what RoVer would rank
there, and the expert action recorded at t labels them. The PRM trains on them as policy-proposal tuples
(`rover_drake/verifiers/prm/policy_tuples.py`). Use demonstrations the policy did not train on, so that its errors are the
ones it makes on new scenes.

One `<episode>.npz` per episode, written atomically: an interrupted run resumes where it stopped. The noise of
episode i is seeded by (seed, i), so a resumed run records what an uninterrupted one would have.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from rover_drake.verifiers.prm.dataset import PROPOSALS_META, proposals_file
from rover_drake.tts.gripper import apply_gripper, gripper_vote

from .action_analysis import first_actions, policy_observation


def episode_proposals(policy: Any, arrays: dict, instruction: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """[T, n, 7]: the policy's n first actions at every tick of one recorded episode, with the voted gripper."""
    steps = int(getattr(policy, "n_obs_steps", 1))
    out = np.empty((len(arrays["state"]), n, 7), dtype=np.float32)
    for t in range(len(out)):
        props = first_actions(policy, policy_observation(arrays, t, instruction, steps), n, rng)
        out[t] = apply_gripper(props, gripper_vote(props))
    if not np.isfinite(out).all():
        raise FloatingPointError("the policy returned non-finite proposals")
    return out


def record(policy: Any, data: str | Path, out: str | Path, n: int = 8, seed: int = 0, progress: bool = True,
           about: dict | None = None) -> Path:
    """Write `out/<episode>.npz` for every labelled episode of `data` (`EpisodeDataset.labelled`) that has none yet,
    and `proposals.json`."""
    from tqdm import tqdm

    from rover_drake.data import EpisodeDataset

    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"N must be an integer >= 1, got {n!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"data": str(Path(data).resolve()), "N": int(n), "seed": int(seed), **(about or {})}
    meta_path = out / PROPOSALS_META
    if meta_path.is_file():
        old = json.loads(meta_path.read_text())
        if {k: old.get(k) for k in meta} != meta:
            raise ValueError(f"{out} holds proposals recorded with other settings ({old}); give another --out")
    meta_path.write_text(json.dumps(meta, indent=1) + "\n")
    episodes = EpisodeDataset(data).labelled()
    if not episodes:
        raise ValueError(f"no labelled episodes in {data} (successful demonstrations or on-policy episodes)")
    todo = [(i, ep) for i, ep in enumerate(episodes) if not proposals_file(out, ep.path).is_file()]
    bar = tqdm(total=sum(len(ep) for _, ep in todo), desc=f"prm-proposals {Path(data).name}", unit="tick",
               disable=not progress)
    for i, ep in todo:
        props = episode_proposals(policy, ep.arrays(), ep.instruction, int(n), np.random.default_rng([seed, i]))
        final = proposals_file(out, ep.path)
        tmp = final.with_suffix(".tmp.npz")
        np.savez(tmp, proposals=props)
        os.replace(tmp, final)
        bar.update(len(ep))
    bar.close()
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, help="a folder of expert demonstrations (`rover-drake collect`)")
    p.add_argument("--policy-checkpoint", default=None, help="Diffusion Policy folder (default: the shipped one)")
    p.add_argument("--N", type=int, default=8, help="proposals per tick")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (one per process)")
    p.add_argument("--out", required=True, help="folder for the proposals (resumed if it exists)")


def run(args: argparse.Namespace) -> int:
    import torch

    from rover_drake.rollout.settings import LoopSettings, dp_checkpoint, make_policy

    torch.set_num_threads(args.threads)
    settings = LoopSettings(policy="dp", policy_checkpoint=args.policy_checkpoint)
    policy, what = make_policy(settings, None)
    out = record(policy, args.data, args.out, n=args.N, seed=args.seed,
                 about={"policy": str(Path(dp_checkpoint(settings)).resolve())})
    print(f"prm-proposals: {what}; N = {args.N}; wrote {out}")
    return 0
