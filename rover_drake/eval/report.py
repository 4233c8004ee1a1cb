"""Evaluation reports: success rate per (condition, method) with a Wilson interval, as JSON, Markdown and a bar plot."""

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
    """{condition: {method: {"n", "successes", "rate", "ci95", "mean_steps", "mean_tick_ms"}}}."""
    groups = defaultdict(list)
    for r in rows:
        groups[(r["condition"], r["method"])].append(r)
    out: dict = defaultdict(dict)
    for (cond, method), rs in sorted(groups.items()):
        n = len(rs)
        k = sum(bool(r["success"]) for r in rs)
        ticks = [r.get("tick_ms", {}).get("total", 0.0) for r in rs]
        out[cond][method] = {"n": n, "successes": k, "rate": k / n, "ci95": list(wilson_interval(k, n)),
                          "mean_steps": sum(r["steps"] for r in rs) / n, "mean_tick_ms": sum(ticks) / n}
    return dict(out)


METHOD_ORDER = ("base", "rover_dg", "rover_random")


def _methods(summary: dict) -> list[str]:
    found = {m for c in summary.values() for m in c}
    return sorted(found, key=lambda m: (METHOD_ORDER.index(m) if m in METHOD_ORDER else len(METHOD_ORDER), m))


def markdown_table(summary: dict) -> str:
    methods = _methods(summary)
    lines = ["| condition | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for cond, by_method in summary.items():
        cells = []
        for m in methods:
            s = by_method.get(m)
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
        methods = _methods(summary)
        width = 0.8 / max(len(methods), 1)
        fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(conds), 3.2))
        for i, method in enumerate(methods):
            xs, ys, lo, hi = [], [], [], []
            for j, c in enumerate(conds):
                s = summary[c].get(method)
                if s is None:
                    continue
                xs.append(j + (i - (len(methods) - 1) / 2) * width)
                ys.append(100 * s["rate"])
                lo.append(100 * (s["rate"] - s["ci95"][0]))
                hi.append(100 * (s["ci95"][1] - s["rate"]))
            ax.bar(xs, ys, width, yerr=[lo, hi], capsize=3, label=method)
        ax.set_xticks(range(len(conds)), conds)
        ax.set_ylabel("success (%)")
        ax.set_ylim(0, 105)
        ax.legend(fontsize=8)
        ax.set_title(f"{rows[0]['task']}: success per method (95% Wilson CI)")
        fig.tight_layout()
        fig.savefig(out_dir / "success.png", dpi=120)
        plt.close(fig)
    return summary
