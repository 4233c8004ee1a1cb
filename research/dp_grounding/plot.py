"""grounding.png: does the Diffusion Policy listen? Left: the instruction-swap gain at the first tick (analyze-actions
--instruction-swap on the validation demonstrations), run 7 against the shipped run 10. Right: the rollout checks
(12 validation episodes, 4 per task) across runs 7-10, from the card's metrics files."""
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

here = Path(__file__).parent
card = here.parents[2] / "models" / "checkpoints" / "dp"
tasks = ("pick_place", "push_button", "stack_bowls")
fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.8))
for k, (name, label) in enumerate((("swap_run7_e26.json", "run 7, epoch 26"), ("swap_shipped.json", "shipped (run 10)"))):
    swap = json.loads((here / name).read_text())["instruction_swap"]
    a.bar(np.arange(3) + 0.38 * (k - 0.5), [swap[t]["instruction_gain_first_tick"] for t in tasks], 0.38, label=label)
a.axhline(1.0, color="k", lw=0.8, ls="--")
a.set_xticks(range(3), tasks)
a.set_ylabel("gap (other instruction) / gap (own)")
a.set_title("instruction gain at the first tick (1 = ignored)")
a.legend(fontsize=8)
x, labels, rows = 0, [], []
for run in (7, 8, 9, 10):
    for r in (json.loads(line) for line in (card / f"metrics_run{run}.jsonl").read_text().splitlines() if line):
        if "rollout_success_pick_place" in r:  # per-task checks start at run 7, epoch 25
            rows.append([r[f"rollout_success_{t}"] for t in tasks])
            labels.append(f"{run}/{r['epoch']}")
rows = np.asarray(rows)
for j, t in enumerate(tasks):
    b.plot(range(len(rows)), rows[:, j], marker="o", label=t)
b.set_xticks(range(len(rows)), labels, fontsize=8)
b.set_xlabel("run / epoch")
b.set_ylim(-0.05, 1.05)
b.set_title("rollout checks (4 validation episodes per task)")
b.legend(fontsize=8)
for ax in (a, b):
    ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(here / "grounding.png", dpi=110)
