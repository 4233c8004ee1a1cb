"""Evaluation reports from the result rows: `summary.json` (success rate per task, condition, method and budget with
a 95% Wilson interval), `paired.json` (methods against each other on the same scenes), `report.md` (the paper's
real-robot table per budget, and the paired comparisons), `ranking.json` and the plots
`success.png`, `success_vs_k.png` (several budgets only) and `ranking.png`.

Averages ("Avg.") are the mean of the per-task-condition success rates, as in the paper's table; the interval
of an average is the Wilson interval of the pooled episodes (every cell has the same episodes, so the pooled rate
equals the mean).
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

from rover_drake.stats import paired_difference_interval, sign_test, wilson_interval

METHOD_ORDER = ("base", "rover_random", "rover_dg", "oracle", "consensus")
METHOD_LABELS = {"base": "base", "rover_random": "RoVer random", "rover_dg": "RoVer DG", "oracle": "oracle",
                 "consensus": "consensus"}
SUMMARY_KEYS = ("task", "condition", "method", "policy", "N", "M", "episodes", "successes", "success_rate",
                "ci_low", "ci_high", "ik_stuck_ticks", "ik_stuck_episodes")


def _order(methods) -> list[str]:
    return sorted(set(methods), key=lambda m: (METHOD_ORDER.index(m) if m in METHOD_ORDER else 99, m))


def summarize(rows: list[dict]) -> list[dict]:
    """One row per (task, condition, method, policy, N, M): `SUMMARY_KEYS`, rates in [0, 1]."""
    groups = defaultdict(list)
    for r in rows:
        groups[(r["task"], r["condition"], r["method"], r.get("policy"), int(r["N"]), int(r["M"]))].append(r)
    out = []
    for (task, cond, method, policy, n, m), rs in groups.items():
        k = sum(bool(r["success"]) for r in rs)
        lo, hi = wilson_interval(k, len(rs))
        ik = [int(r["ik_stuck_ticks"]) for r in rs if r.get("ik_stuck_ticks") is not None]  # rows before it: none
        out.append({"task": task, "condition": cond, "method": method, "policy": policy, "N": n, "M": m,
                    "episodes": len(rs), "successes": k, "success_rate": k / len(rs), "ci_low": lo, "ci_high": hi,
                    "ik_stuck_ticks": sum(ik) if ik else None,
                    "ik_stuck_episodes": sum(v > 0 for v in ik) if ik else None})
    rank = {m: i for i, m in enumerate(METHOD_ORDER)}
    out.sort(key=lambda s: (s["task"], s["condition"], s["N"] + s["M"], rank.get(s["method"], 99), s["method"]))
    return out


def budgets(summary: list[dict]) -> list[tuple[int, int]]:
    """The (N, M) budgets of the RoVer-style methods, by K; [(1, 0)] when only base ran."""
    found = sorted({(s["N"], s["M"]) for s in summary if s["method"] != "base"}, key=lambda b: (b[0] + b[1], b))
    return found or [(1, 0)]


def _cells(summary: list[dict]) -> list[tuple[str, str]]:
    seen: list[tuple[str, str]] = []
    for s in summary:
        if (s["task"], s["condition"]) not in seen:
            seen.append((s["task"], s["condition"]))
    return seen


def _at(summary: list[dict], budget: tuple[int, int]) -> dict:
    """{(task, condition, method): summary row} at one budget, base at its own (1, 0)."""
    return {(s["task"], s["condition"], s["method"]): s for s in summary
            if (s["method"] == "base" and (s["N"], s["M"]) == (1, 0)) or (s["N"], s["M"]) == tuple(budget)}


def average(entries: list[dict]) -> dict | None:
    """The "Avg." of some summary rows: mean rate over them, pooled counts and the pooled Wilson interval."""
    if not entries:
        return None
    k = sum(e["successes"] for e in entries)
    n = sum(e["episodes"] for e in entries)
    lo, hi = wilson_interval(k, n)
    return {"success_rate": sum(e["success_rate"] for e in entries) / len(entries), "successes": k, "episodes": n,
            "ci_low": lo, "ci_high": hi, "cells": len(entries)}


def _cell(s: dict | None) -> str:
    if s is None:
        return "-"
    return (f"{100 * s['success_rate']:.1f}% [{100 * s['ci_low']:.0f}, {100 * s['ci_high']:.0f}] "
            f"({s['successes']}/{s['episodes']})")


def markdown_tables(summary: list[dict]) -> str:
    """Per budget: rows = task-conditions and an "Avg." row, one column per method; then the paper's layout
    (rows = methods, columns = task-conditions and Avg.)."""
    methods = _order(s["method"] for s in summary)
    cells = _cells(summary)
    lines = []
    for budget in budgets(summary):
        at = _at(summary, budget)
        n, m = budget
        lines += [f"## K = {n + m} (N = {n}, M = {m}; base: N = 1, M = 0)", "",
                  "Success rate, 95% Wilson interval, (successes/episodes).", "",
                  "| task / condition | " + " | ".join(METHOD_LABELS.get(x, x) for x in methods) + " |",
                  "|---|" + "---|" * len(methods)]
        for task, cond in cells:
            lines.append(f"| {task} / {cond} | " + " | ".join(_cell(at.get((task, cond, x))) for x in methods) + " |")
        avgs = {x: average([at[(t, c, x)] for t, c in cells if (t, c, x) in at]) for x in methods}
        lines.append("| **Avg.** | " + " | ".join(_cell(avgs[x]) for x in methods) + " |")
        lines += ["", "Paper layout (real-robot table), success %:", "",
                  "| Method | " + " | ".join(f"{t} {c}" for t, c in cells) + " | Avg. |",
                  "|---|" + "---|" * (len(cells) + 1)]
        for x in methods:
            vals = [at.get((t, c, x)) for t, c in cells]
            row = [("-" if v is None else f"{100 * v['success_rate']:.0f}%") for v in vals]
            avg = "-" if avgs[x] is None else f"{100 * avgs[x]['success_rate']:.1f}%"
            lines.append(f"| {METHOD_LABELS.get(x, x)} | " + " | ".join(row) + f" | {avg} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def ranking_summary(rows: list[dict]) -> list[dict]:
    """PRM ranking quality on the policy's own candidates, per (task, method, N, M) over the PRM methods' rows:
    `top1_oracle` (fraction of selection ticks where the PRM's choice is the candidate nearest to the expert, i.e.
    the oracle's choice), mean `spearman` (PRM reward vs. minus the distance to the expert), and the mean
    distance to the expert of the chosen / nearest / first candidate; tick-weighted over episodes."""
    groups = defaultdict(list)
    for r in rows:
        if r.get("ranking") and r["ranking"].get("ticks"):
            groups[(r["task"], r["method"], int(r["N"]), int(r["M"]))].append(r["ranking"])
    out = []
    for (task, method, n, m), rs in sorted(groups.items()):
        entry = {"task": task, "method": method, "N": n, "M": m, "episodes": len(rs),
                 "ticks": sum(x["ticks"] for x in rs)}
        for key in ("top1_oracle", "spearman", "chosen_dist", "oracle_dist", "first_dist"):
            pairs = [(x[key], x["ticks"]) for x in rs if x.get(key) is not None]
            w = sum(t for _, t in pairs)
            entry[key] = sum(v * t for v, t in pairs) / w if w else None
        entry["chance_top1"] = 1.0 / (n + m)
        out.append(entry)
    return out


def _ranking_markdown(ranking: list[dict]) -> str:
    if not ranking:
        return ""
    lines = ["## PRM ranking on the policy's candidates", "",
             "Per selection tick: is the PRM's choice the candidate nearest to the scripted expert (top-1 = oracle; "
             "chance 1/K), and the Spearman correlation of PRM reward with minus the distance to the expert; "
             "distances in normalized 6-D pose units.", "",
             "| task | method | K | ticks | top-1 = oracle | chance | Spearman | dist chosen | dist oracle | "
             "dist first proposal |", "|---|---|---|---|---|---|---|---|---|---|"]

    def f(v, d=3):
        return "-" if v is None else f"{v:.{d}f}"

    for e in ranking:
        lines.append(f"| {e['task']} | {METHOD_LABELS.get(e['method'], e['method'])} | {e['N'] + e['M']} | "
                     f"{e['ticks']} | {f(e['top1_oracle'])} | {f(e['chance_top1'])} | {f(e['spearman'])} | "
                     f"{f(e['chosen_dist'])} | {f(e['oracle_dist'])} | {f(e['first_dist'])} |")
    return "\n".join(lines) + "\n"


PAIRED_KEYS = ("K", "a", "b", "scenes", "a_successes", "b_successes", "won", "lost", "difference", "diff_low",
               "diff_high", "p_sign_test")
PAIRED_FIRST = ("rover_dg", "rover_random")  # the methods whose gains the paired section is about


def paired_summary(rows: list[dict]) -> list[dict]:
    """Per budget K: each of `PAIRED_FIRST` against every other method, on the scenes (task, condition, seed) both
    ran; base's rows (K = 1) pair with every budget. `PAIRED_KEYS`: scenes won and lost (solved by one only), the
    difference of success rates a - b with its paired 95% interval, and the two-sided sign test."""
    outcome: dict[tuple[str, int], dict] = defaultdict(dict)  # (method, K) -> {scene: success}
    for r in rows:
        outcome[(r["method"], int(r["N"]) + int(r["M"]))][(r["task"], r["condition"], r["seed"])] = bool(r["success"])
    ks = sorted({k for m, k in outcome if m != "base"})
    out = []
    for k in ks:
        at = {m: o for (m, kk), o in outcome.items() if kk == k or (m == "base" and kk == 1)}
        for a in (m for m in PAIRED_FIRST if m in at):
            for b in _order(at):
                if b == a or (b in PAIRED_FIRST and PAIRED_FIRST.index(b) < PAIRED_FIRST.index(a)):
                    continue  # each pair once
                scenes = sorted(set(at[a]) & set(at[b]))
                if not scenes:
                    continue
                xa = [at[a][s] for s in scenes]
                xb = [at[b][s] for s in scenes]
                both = sum(u and v for u, v in zip(xa, xb))
                won = sum(u and not v for u, v in zip(xa, xb))
                lost = sum(v and not u for u, v in zip(xa, xb))
                lo, hi = paired_difference_interval(both, won, lost, len(scenes) - both - won - lost)
                out.append({"K": k, "a": a, "b": b, "scenes": len(scenes), "a_successes": both + won,
                            "b_successes": both + lost, "won": won, "lost": lost,
                            "difference": (won - lost) / len(scenes), "diff_low": lo, "diff_high": hi,
                            "p_sign_test": sign_test(won, lost)})
    return out


def _paired_markdown(paired: list[dict]) -> str:
    if not paired:
        return ""
    lines = ["## Paired scenes", "",
             "Two methods on the same scenes: scenes won and lost (solved by one method only), the difference of "
             "success rates with its paired 95% interval (Newcombe), and the two-sided sign test on the scenes won "
             "and lost.", "",
             "| K | method | against | scenes | won / lost | difference [95% interval] | sign test p |",
             "|---|---|---|---|---|---|---|"]
    for e in paired:
        lines.append(f"| {e['K']} | {METHOD_LABELS.get(e['a'], e['a'])} | {METHOD_LABELS.get(e['b'], e['b'])} | "
                     f"{e['scenes']} | {e['won']} / {e['lost']} | {100 * e['difference']:+.1f} "
                     f"[{100 * e['diff_low']:+.1f}, {100 * e['diff_high']:+.1f}] | {e['p_sign_test']:.2g} |")
    return "\n".join(lines) + "\n"


def _ik_markdown(summary: list[dict]) -> str:
    """Per method: the control ticks in which an arm's differential IK saturated (found no solution or was stuck),
    summed over the episodes that recorded them, and how many episodes had any."""
    per: dict[str, list[int]] = {}
    for s in summary:
        if s.get("ik_stuck_ticks") is not None:
            acc = per.setdefault(s["method"], [0, 0, 0])
            acc[0] += s["ik_stuck_ticks"]
            acc[1] += s["ik_stuck_episodes"]
            acc[2] += s["episodes"]
    if not per:
        return ""
    lines = ["## Differential IK saturation", "",
             "Control ticks in which an arm's differential IK found no solution or was stuck (`ik_stuck_ticks` of "
             "the result rows), and the episodes with any.", "",
             "| method | episodes | ik_stuck_ticks | episodes with any |", "|---|---|---|---|"]
    for m in _order(per):
        ticks, hit, n = per[m]
        lines.append(f"| {METHOD_LABELS.get(m, m)} | {n} | {ticks} | {hit} |")
    return "\n".join(lines) + "\n"


def write_report(rows: list[dict], out_dir, methods=None) -> list[dict]:
    """Writes summary.json, ranking.json, report.md and the plots into out_dir; returns the summary."""
    out_dir = Path(out_dir)
    if methods is not None:
        rows = [r for r in rows if r["method"] in methods]
    summary = summarize(rows)
    ranking = ranking_summary(rows)
    paired = paired_summary(rows)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    (out_dir / "paired.json").write_text(json.dumps(paired, indent=2))
    (out_dir / "ranking.json").write_text(json.dumps(ranking, indent=2))
    policies = sorted({str(r.get("policy")) for r in rows})
    head = [f"# Evaluation: policy {', '.join(policies) or '-'}", "",
            f"{len(rows)} episodes; seeds per cell: {max((s['episodes'] for s in summary), default=0)}.", ""]
    ik = _ik_markdown(summary)
    sections = [markdown_tables(summary), _paired_markdown(paired), _ranking_markdown(ranking), ik]
    (out_dir / "report.md").write_text("\n".join(head) + "\n" + "\n".join(s for s in sections if s))
    if summary:
        _plot_success(summary, out_dir / "success.png")
        if len(budgets(summary)) > 1:
            _plot_vs_k(summary, out_dir / "success_vs_k.png")
    if ranking:
        _plot_ranking(ranking, out_dir / "ranking.png")
    return summary


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plot_success(summary: list[dict], path: Path) -> None:
    """Bars per task-condition and method at the largest budget, with Wilson intervals."""
    plt = _plt()
    budget = budgets(summary)[-1]
    at = _at(summary, budget)
    cells = _cells(summary)
    methods = _order(s["method"] for s in summary)
    width = 0.8 / max(len(methods), 1)
    fig, ax = plt.subplots(figsize=(2.0 + 1.4 * len(cells), 3.4))
    for i, x in enumerate(methods):
        xs, ys, lo, hi = [], [], [], []
        for j, (t, c) in enumerate(cells):
            s = at.get((t, c, x))
            if s is None:
                continue
            xs.append(j + (i - (len(methods) - 1) / 2) * width)
            ys.append(100 * s["success_rate"])
            lo.append(max(0.0, 100 * (s["success_rate"] - s["ci_low"])))  # >= 0 (rounding at 0 % / 100 %)
            hi.append(max(0.0, 100 * (s["ci_high"] - s["success_rate"])))
        ax.bar(xs, ys, width, yerr=[lo, hi], capsize=2, label=METHOD_LABELS.get(x, x))
    ax.set_xticks(range(len(cells)), [f"{t}\n{c}" for t, c in cells], fontsize=7)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7, ncol=min(len(methods), 5))
    ax.set_title(f"success per task-condition, K = {sum(budget)} (95% Wilson)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_vs_k(summary: list[dict], path: Path) -> None:
    """Average success over task-conditions against K: DG vs random (and consensus), oracle and base as
    references; pooled Wilson intervals."""
    plt = _plt()
    cells = _cells(summary)
    bs = [b for b in budgets(summary) if b != (1, 0)]
    fig, ax = plt.subplots(figsize=(4.8, 3.4))
    styles = {"rover_dg": ("tab:blue", "-o"), "rover_random": ("tab:red", "-s"), "oracle": ("0.3", "--^"),
              "consensus": ("tab:green", ":d")}
    for x in _order(s["method"] for s in summary):
        if x == "base":
            continue
        ks, ys, lo, hi = [], [], [], []
        for b in bs:
            at = _at(summary, b)
            avg = average([at[(t, c, x)] for t, c in cells if (t, c, x) in at])
            if avg is None:
                continue
            ks.append(sum(b))
            ys.append(100 * avg["success_rate"])
            lo.append(max(0.0, 100 * (avg["success_rate"] - avg["ci_low"])))
            hi.append(max(0.0, 100 * (avg["ci_high"] - avg["success_rate"])))
        color, fmt = styles.get(x, (None, "-"))
        ax.errorbar(ks, ys, yerr=[lo, hi], fmt=fmt, color=color, capsize=2, label=METHOD_LABELS.get(x, x))
    base = average([s for s in summary if s["method"] == "base"])
    if base is not None:
        ax.axhline(100 * base["success_rate"], color="k", lw=1, ls="-.", label="base (K = 1)")
        ax.axhspan(100 * base["ci_low"], 100 * base["ci_high"], color="k", alpha=0.08)
    ax.set_xscale("log", base=2)
    ks_all = [sum(b) for b in bs]
    ax.set_xticks(ks_all, [str(k) for k in ks_all])
    ax.set_xlabel("K = N + M candidates per tick (N = K/4)")
    ax.set_ylabel("avg. success over task-conditions (%)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_ranking(ranking: list[dict], path: Path) -> None:
    """Per task at the largest budget: PRM top-1 = oracle (with chance 1/K) and mean Spearman."""
    plt = _plt()
    top = max(e["N"] + e["M"] for e in ranking)
    es = [e for e in ranking if e["N"] + e["M"] == top]
    tasks = sorted({e["task"] for e in es})
    methods = _order(e["method"] for e in es)
    width = 0.8 / max(len(methods), 1)
    fig, axes = plt.subplots(1, 2, figsize=(2.5 + 2.0 * len(tasks), 3.2))
    for ax, key, title in ((axes[0], "top1_oracle", "PRM choice = oracle's"),
                           (axes[1], "spearman", "Spearman(reward,\n-dist to expert)")):
        for i, x in enumerate(methods):
            vals = [next((e[key] for e in es if e["task"] == t and e["method"] == x), None) for t in tasks]
            xs = [j + (i - (len(methods) - 1) / 2) * width for j in range(len(tasks))]
            ax.bar(xs, [0.0 if v is None else v for v in vals], width, label=METHOD_LABELS.get(x, x))
        if key == "top1_oracle":
            ax.axhline(1.0 / top, color="k", ls="--", lw=1, label="chance 1/K")
            ax.set_ylim(0, 1)
        else:
            ax.axhline(0.0, color="k", lw=0.8)
            ax.set_ylim(-1, 1)
        ax.set_xticks(range(len(tasks)), tasks, fontsize=8)
        ax.set_title(f"{title}, K = {top}", fontsize=8)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
