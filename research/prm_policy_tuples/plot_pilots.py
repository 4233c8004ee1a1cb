"""The pilots' validation ranking on held-out policy-proposal tuples against epoch: python plot_pilots.py"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).parent
RUNS = {"pilot (ViT patch 16; warm restart after epoch 12)": "pilot_metrics.jsonl",
        "pilot, ViT patch 8": "pilot_p8_metrics.jsonl"}

fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
for label, name in RUNS.items():
    path = HERE / name
    if not path.is_file():
        continue
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    for ax, key in zip(axes, ("val_policy_pairwise_acc", "val_policy_top1")):
        ax.plot([r["epoch"] for r in rows], [r[key] for r in rows], marker="o", ms=3, label=label)
for ax, title, chance in zip(axes, ("pairs ranked right", "nearest candidate on top"), (0.5, 0.2)):
    ax.axhline(chance, color="k", lw=0.6, ls=":")
    ax.set_title(f"held-out policy-proposal tuples: {title}", fontsize=9)
    ax.set_xlabel("epoch")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(HERE / "pilots.png", dpi=110)
