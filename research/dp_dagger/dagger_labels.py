"""Why DAgger round 1 failed on pick_place: the expert's labels at the states the DP (run 10) reaches.

Reads on-policy folders (`rover-drake collect --policy-checkpoint`) and prints the label statistics quoted in
README.md; with --figure PNG, also plots the first failed episode of the first folder.
Usage: python dagger_labels.py ONP_FOLDER [ONP_FOLDER ...] [--figure PNG]
"""
import json
import sys
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def named_block_xy(meta):
    words = meta["instruction"].split()
    blocks = [o for o in meta["scene"]["objects"] if o["kind"] == "block"]
    named = [o for o in blocks if o["color"] in words[:words.index("in") if "in" in words else len(words)]]
    return np.array(named[0]["position"][:2]) if named else None


args = sys.argv[1:]
figure = None
if "--figure" in args:
    i = args.index("--figure")
    figure, args = Path(args[i + 1]), args[:i] + args[i + 2:]
ticks = up = up_still = 0
episodes = []
for folder in map(Path, args):
    for ep in sorted(folder.glob("episode_*")):
        meta = json.loads((ep / "meta.json").read_text())
        if meta["success"]:
            continue
        z = np.load(ep / "steps.npz")
        s, a = z["state"], z["action"]
        ticks += len(a)
        rising = a[:, 2] > 0.9
        up += rising.sum()
        up_still += (rising & (np.abs(a[:, :2]).max(1) < 0.05)).sum()
        episodes.append((meta, s, a))
print(f"failed on-policy pick_place episodes: {len(episodes)}, ticks {ticks}")
print(f"expert label z > 0.9 (rise): {up / ticks:.1%} of ticks; rise with |x|, |y| < 0.05 (no lateral "
      f"information): {up_still / ticks:.1%}")

if figure is None:
    sys.exit(0)
meta, s, a = episodes[0]
xy = named_block_xy(meta)
t = np.arange(len(s))
fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
ax[0].plot(t, (s[:, 2] - 0.75) * 100, label="gripper height above table (cm)")
if xy is not None:
    ax[0].plot(t, np.linalg.norm(s[:, :2] - xy, axis=1) * 100, label="xy distance to the named block (cm)")
ax[0].legend(fontsize=8)
ax[0].set_title(f"DP run 10 executing, seed {meta['seed']}: \"{meta['instruction']}\"", fontsize=9)
for i, name in enumerate(["x", "y", "z"]):
    ax[1].plot(t, a[:, i], label=f"expert label {name}", lw=1)
ax[1].set_xlabel("tick")
ax[1].set_ylabel("action")
ax[1].legend(fontsize=8)
fig.tight_layout()
fig.savefig(figure, dpi=110)
