"""How well can the expert's pose action be predicted at the states the DP visits, from privileged state rather
than pixels? An upper reference for any verifier's expert-pose estimate (and so for directions that point at it).

    python research/prm_locator/expert_predictability.py --data D/*_seen_8000 --out OUT.json

On expert-labelled on-policy episodes (`rover-drake collect`, with object poses), a small MLP regresses the
expert's 6-D pose action from features of the true scene, trained on nine tenths of the episodes and measured on
the rest (whole episodes held out, every tenth by index). Feature sets, each adding to the one before:
- `state`: the robot state (tool pose, gripper), the task, and the named object's and place's true positions,
  as such and relative to the tool, with the object's yaw;
- `symmetry`: and the named object's yaw relative to the tool's, as the sine and cosine of 2x and 4x that angle
  (what a symmetric block's grasp yaw depends on);
- `time`: and the episode time;
- `history`: and the robot state's change over the last 1, 2 and 4 ticks (what a verifier with a history of
  observations could see);
- `previous`: and the expert's previous action (what a hidden phase would show through).
Reported per set: the held-out mean 6-D distance of the estimate to the expert's action (what `val_expert_error`
of `train-prm` reports for a PRM's expert head), per task, and the per-dimension RMS error.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

TASKS = ("pick_place", "stack_bowls", "push_button")
SETS = ("state", "symmetry", "time", "history", "previous")
HISTORY = (1, 2, 4)  # ticks back: the robot state's change over each


def episode_features(ep) -> tuple[dict[str, np.ndarray], np.ndarray, str]:
    """Each feature set's own columns {set: [T, F_set]} (a set's inputs are its columns and every earlier set's) and
    the [T, 6] expert pose actions of one episode."""
    a = ep.arrays()
    state, action = a["state"].astype(np.float64), a["action"].astype(np.float64)
    xyz, yaw = a["object_xyz"].astype(np.float64), a["object_yaw"].astype(np.float64)
    scene = ep.meta["scene"]
    names = [o["name"] for o in scene["objects"]]
    target = scene.get("target", {})
    task = np.zeros((len(state), len(TASKS)))
    task[:, TASKS.index(ep.meta["task"])] = 1.0
    cols = [state, task]
    for role in ("object", "place"):
        name = target.get(role)
        if name in names:
            i = names.index(name)
            cols += [xyz[:, i], xyz[:, i] - state[:, :3], np.stack([np.sin(yaw[:, i]), np.cos(yaw[:, i])], 1)]
        else:
            cols.append(np.zeros((len(state), 8)))
    name = target.get("object")
    rel = yaw[:, names.index(name)] - state[:, 5] if name in names else np.zeros(len(state))
    blocks = {
        "state": np.concatenate(cols, axis=1),
        "symmetry": np.stack([f(k * rel) for k in (2, 4) for f in (np.sin, np.cos)], axis=1),
        "time": a["time"][:, None].astype(np.float64),
        "history": np.concatenate([state - np.concatenate([np.repeat(state[:1], k, axis=0), state[:-k]])
                                   for k in HISTORY], axis=1),
        "previous": np.concatenate([np.zeros((1, action.shape[1])), action[:-1]]),
    }
    return blocks, action[:, :6], ep.meta["task"]


def main() -> None:
    import torch
    from torch import nn

    from rover_drake.data import EpisodeDataset

    ap = argparse.ArgumentParser()
    ap.add_argument("--data", nargs="+", required=True)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)

    rows = []  # (features, targets, task, held out)
    n = 0
    for folder in args.data:
        for ep in EpisodeDataset(folder):
            blocks, y, task = episode_features(ep)
            rows.append((np.concatenate([blocks[s] for s in SETS], axis=1), y, task, n % 10 == 0))
            n += 1
    # a set's inputs: the leading columns, up to the end of its own block
    width = dict(zip(SETS, np.cumsum([blocks[s].shape[1] for s in SETS]).tolist()))
    out = {"settings": {"data": [Path(d).name for d in args.data], "episodes": n, "epochs": args.epochs,
                        "seed": args.seed}, "results": {}}
    tr = [r for r in rows if not r[3]]
    te = [r for r in rows if r[3]]
    for name in SETS:
        cols = width[name]
        xtr = np.concatenate([r[0][:, :cols] for r in tr]); ytr = np.concatenate([r[1] for r in tr])
        mu, sd = xtr.mean(0), xtr.std(0) + 1e-6
        x = torch.tensor((xtr - mu) / sd, dtype=torch.float32); y = torch.tensor(ytr, dtype=torch.float32)
        net = nn.Sequential(nn.Linear(cols, 256), nn.GELU(), nn.Linear(256, 256), nn.GELU(), nn.Linear(256, 256),
                            nn.GELU(), nn.Linear(256, 6))
        opt = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=1e-4)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, args.epochs)
        for _ in range(args.epochs):
            perm = torch.randperm(len(x))
            for i in range(0, len(x), 256):
                b = perm[i:i + 256]
                loss = nn.functional.mse_loss(net(x[b]), y[b])
                opt.zero_grad(); loss.backward(); opt.step()
            sched.step()
        res = {}
        with torch.no_grad():
            for split, group in (("train", tr), ("held_out", te)):
                for task in (*TASKS, "all"):
                    g = [r for r in group if task in ("all", r[2])]
                    if not g:
                        continue
                    xg = torch.tensor((np.concatenate([r[0][:, :cols] for r in g]) - mu) / sd, dtype=torch.float32)
                    err = net(xg).numpy() - np.concatenate([r[1] for r in g])
                    res[f"{split}/{task}"] = {"ticks": len(err),
                                              "mean_distance": float(np.linalg.norm(err, axis=1).mean()),
                                              "rms_per_dim": np.sqrt((err ** 2).mean(0)).round(4).tolist()}
        out["results"][name] = res
        print(name, json.dumps({k: round(v["mean_distance"], 3) for k, v in res.items()}), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
