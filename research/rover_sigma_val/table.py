"""The README's tables from every folder's results.jsonl: successes per cell over all 20 scenes, and over the
first 10 (the scenes RoVer-DG ran on). usage: python table.py [FOLDER]"""
import collections
import json
import re
import sys
from pathlib import Path

root = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).parent)
CELLS = ["pick_place/seen", "pick_place/unseen_object", "stack_bowls/unseen_position"]
rows = collections.defaultdict(lambda: collections.defaultdict(list))  # label -> cell -> [(seed, success)]
for d in sorted(root.glob("*/results.jsonl")):
    kind, sigma = re.fullmatch(r"(s|dg|dghead|dgcos)([0-9.]+)(_[a-z])?", d.parent.name).group(1, 2)
    sigma += {"dghead": ", reward head alone", "dgcos": ", cosine term"}.get(kind, "")
    for line in d.read_text().splitlines():
        r = json.loads(line)
        label = "base" if r["method"] == "base" else f"{r['method']}, sigma {sigma}"
        rows[label][f"{r['task']}/{r['condition']}"].append((r["seed"], bool(r["success"])))
for title, keep in (("all 20 scenes per cell", lambda s: True), ("first 10 scenes per cell", lambda s: s < 50610)):
    print(f"\n{title}\n| method | " + " | ".join(CELLS) + " | all |\n" + "|---" * (len(CELLS) + 2) + "|")
    for label in sorted(rows, key=lambda k: (k != "base", k)):
        got = {c: [ok for s, ok in rows[label][c] if keep(s)] for c in CELLS}
        if title.startswith("all") and any(len(v) < 20 for v in got.values()):
            continue
        n, k = sum(len(v) for v in got.values()), sum(sum(v) for v in got.values())
        print(f"| {label} | " + " | ".join(f"{sum(v)}/{len(v)}" for v in got.values()) + f" | {k}/{n} ({100 * k / n:.0f}%) |")
