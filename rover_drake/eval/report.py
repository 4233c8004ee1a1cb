"""Evaluation reports: success rate per (condition, arm) with a Wilson interval, as JSON, Markdown and a bar plot."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95% Wilson score interval of a success rate; (0, 1) when n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize(rows: list[dict]) -> dict:
    """{condition: {arm: {"n", "successes", "rate", "ci95", "mean_steps", "mean_tick_ms"}}}."""
    groups = defaultdict(list)
    for r in rows:
        groups[(r["condition"], r["arm"])].append(r)
    out: dict = defaultdict(dict)
    for (cond, arm), rs in sorted(groups.items()):
        n = len(rs)
        k = sum(bool(r["success"]) for r in rs)
        ticks = [r.get("tick_ms", {}).get("total", 0.0) for r in rs]
        out[cond][arm] = {"n": n, "successes": k, "rate": k / n, "ci95": list(wilson_interval(k, n)),
                          "mean_steps": sum(r["steps"] for r in rs) / n, "mean_tick_ms": sum(ticks) / n}
    return dict(out)


def markdown_table(summary: dict) -> str:
    arms = sorted({a for c in summary.values() for a in c}, key=lambda a: ("base", "dg", "random").index(a)
                  if a in ("base", "dg", "random") else 9)
    lines = ["| condition | " + " | ".join(arms) + " |", "|---|" + "---|" * len(arms)]
    for cond, by_arm in summary.items():
        cells = []
        for a in arms:
            s = by_arm.get(a)
            cells.append("-" if s is None else f"{100 * s['rate']:.0f}% ({s['successes']}/{s['n']})")
        lines.append(f"| {cond} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_report(rows: list[dict], out_dir: Path) -> dict:
    """Writes summary.json, report.md and success.png (matplotlib, Agg) into out_dir."""
    out_dir = Path(out_dir)
    summary = summarize(rows)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    (out_dir / "report.md").write_text(markdown_table(summary))
    if summary:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        conds = list(summary)
        arms = sorted({a for c in summary.values() for a in c})
        width = 0.8 / max(len(arms), 1)
        fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(conds), 3.2))
        for i, arm in enumerate(arms):
            xs, ys, lo, hi = [], [], [], []
            for j, c in enumerate(conds):
                s = summary[c].get(arm)
                if s is None:
                    continue
                xs.append(j + (i - (len(arms) - 1) / 2) * width)
                ys.append(100 * s["rate"])
                lo.append(100 * (s["rate"] - s["ci95"][0]))
                hi.append(100 * (s["ci95"][1] - s["rate"]))
            ax.bar(xs, ys, width, yerr=[lo, hi], capsize=3, label=arm)
        ax.set_xticks(range(len(conds)), conds)
        ax.set_ylabel("success (%)")
        ax.set_ylim(0, 105)
        ax.legend(fontsize=8)
        ax.set_title(f"{rows[0]['task']}: success per arm (95% Wilson CI)")
        fig.tight_layout()
        fig.savefig(out_dir / "success.png", dpi=120)
        plt.close(fig)
    return summary
