"""Held-out metrics of two locator verifiers on the same rows: the episodes a train-locator run held out.

    python docs/results/locator_library/compare.py RUN OUT.json DATA_FOLDER [...]   (and OUT.png: a picture)

RUN is a `rover-drake train-locator` run folder (its train_config.json gives the split); the shipped verifier
(`models/checkpoints/locator`) and RUN/final are measured with `train_locator.held_out_metrics`.
"""
import json
import sys

import torch

from rover_drake.verifiers.locator.locator_data import load_locator_rows
from rover_drake.verifiers.locator.modeling_locator import LocatorVerifier
from rover_drake.verifiers.locator.train_locator import FINAL, TRAIN_CONFIG_NAME, LocatorTrainConfig, held_out_metrics


def main(run, out, folders):
    torch.set_num_threads(1)
    tc = LocatorTrainConfig.load(f"{run}/{TRAIN_CONFIG_NAME}")
    models = {"shipped": LocatorVerifier.from_pretrained("models/checkpoints/locator"),
              "library": LocatorVerifier.from_pretrained(f"{run}/{FINAL}")}
    rows = load_locator_rows(folders, models["library"].config, stride=tc.stride, swap_stride=tc.swap_stride)
    _, held = rows.split(tc.val_fraction, tc.seed)
    result = {name: held_out_metrics(m, held) for name, m in models.items()}
    json.dump({"run": run, "folders": folders, "held_out_rows": len(held), **result}, open(out, "w"), indent=1)
    picture(models, held, out.replace(".json", ".png"))
    for name, per_task in result.items():
        for task, m in per_task.items():
            print(f"{name:>8} {task:>12}: " + ", ".join(f"{k}={v:.3f}" for k, v in m.items() if k != "rows"))


def picture(models, held, path, per_task=4):
    """Held-out frames, `per_task` per task (own words, from different episodes): the true points (white rings)
    and each model's located ones (object: o, place: x)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from rover_drake.verifiers.locator.modeling_locator import TablePlane

    cfg = models["library"].config
    plane = TablePlane(cfg)
    own = np.flatnonzero(held.labelled)
    picks = []
    for t in range(len(cfg.tasks)):
        eps = [e for e in np.unique(held.episode[own]) if held.task[own][held.episode[own] == e][0] == t][:per_task]
        picks += [own[held.episode[own] == e][len(own[held.episode[own] == e]) // 3] for e in eps]
    sub = held.subset(np.array(picks))
    from rover_drake.verifiers.locator.train_locator import locate
    located = {name: locate(m, sub) for name, m in models.items()}
    cols = per_task
    fig, axes = plt.subplots(len(cfg.tasks), cols, figsize=(2.4 * cols, 2.4 * len(cfg.tasks)), squeeze=False)
    colours = {"shipped": "tab:orange", "library": "tab:cyan"}
    for ax in axes.flat:
        ax.axis("off")
    for i in range(len(sub)):
        ax = axes[sub.task[i], i % cols]
        ax.imshow(sub.image[i])
        uv = plane.pixel_of(sub.points[i])
        ax.scatter(uv[:, 0], uv[:, 1], s=90, facecolors="none", edgecolors="white", linewidths=1.5)
        for name, pts in located.items():
            p = plane.pixel_of(pts[i])
            ax.scatter(p[0, 0], p[0, 1], s=25, marker="o", color=colours[name])
            ax.scatter(p[1, 0], p[1, 1], s=30, marker="x", color=colours[name])
        r0, r1, c0, c1 = cfg.crop  # the table crop the locator sees, with a margin
        ax.set_xlim(c0 - 6, c1 + 6)
        ax.set_ylim(r1 + 6, r0 - 6)
        ax.set_title(cfg.tasks[sub.task[i]], fontsize=8)
    fig.suptitle("held-out ticks: true points (rings); shipped V2 (orange), train-locator (cyan); o object, x place",
                 fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
