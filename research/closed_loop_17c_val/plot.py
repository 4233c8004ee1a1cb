"""Success per rule over the three validation cells (60 scenes each), with 95% Wilson intervals: success.png."""
import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

here = Path(__file__).parent
rows = [json.loads(line) for f in ("cl1.jsonl", "cl2.jsonl", "cl3.jsonl") for line in (here / f).read_text().splitlines() if line]
order = ["base", "consensus", "dg", "dg_w1", "bon_prm", "toward_0.25", "toward_0.5", "bon_oracle"]
label = {"base": "base", "consensus": "consensus", "dg": "RoVer-DG", "dg_w1": "RoVer-DG +\nconsensus prior",
         "bon_prm": "PRM best of 8\nproposals", "toward_0.25": "a quarter of the\nway to the expert", "toward_0.5": "halfway to\nthe expert", "bon_oracle": "oracle best of\n8 proposals"}


def wilson(k, n, z=1.96):
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return c - h, c + h


methods = [m for m in order if any(r["method"] == m for r in rows)]
k = [sum(r["success"] for r in rows if r["method"] == m) for m in methods]
n = [sum(1 for r in rows if r["method"] == m) for m in methods]
rate = [a / b for a, b in zip(k, n)]
lo, hi = zip(*(wilson(a, b) for a, b in zip(k, n)))
fig, ax = plt.subplots(figsize=(9, 4))
ax.bar(range(len(methods)), rate, color=["0.6", "0.4"] + ["tab:blue"] * 3 + ["tab:orange"] * 2 + ["tab:green"])
ax.errorbar(range(len(methods)), rate, yerr=[[r - l for r, l in zip(rate, lo)], [h - r for r, h in zip(rate, hi)]],
            fmt="none", ecolor="k", capsize=4)
for i, (a, b) in enumerate(zip(k, n)):
    ax.text(i, 0.02, f"{a}/{b}", ha="center", color="w", fontsize=9)
ax.set_xticks(range(len(methods)), [label[m] for m in methods], fontsize=8)
ax.set_ylabel("success (3 cells x 20 validation scenes)")
ax.set_ylim(0, 1)
ax.set_title("DP run 17c on 60 validation scenes (pick_place seen, unseen_position; stack_bowls unseen_position)", fontsize=10)
fig.tight_layout()
fig.savefig(here / "success.png", dpi=120)
print(dict(zip(methods, zip(k, n))), file=sys.stderr)
