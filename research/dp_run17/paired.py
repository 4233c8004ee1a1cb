"""Two evaluations of the same scenes: per cell, the scenes only one of them solved, and a one-sided sign test.
From the repository root, `python docs/results/dp_run17/paired.py [A B]` (folders under docs/results); the default
is the README's comparison, run 17c against run 16a."""

import collections
import json
import math
import sys
from pathlib import Path

RESULTS = Path("docs/results")


def outcomes(folder: str) -> dict:
    with open(RESULTS / folder / "results.jsonl") as f:
        return {(r["task"], r["condition"], r["seed"]): bool(r["success"]) for r in map(json.loads, f)}


def sign_test(wins: int, losses: int) -> float:
    n = wins + losses
    return sum(math.comb(n, i) for i in range(wins, n + 1)) / 2 ** n


a_name, b_name = sys.argv[1:3] if len(sys.argv) == 3 else ("eval_dp_base", "eval_dp_base_run16a")
new, old = outcomes(a_name), outcomes(b_name)
cells = collections.defaultdict(lambda: [0, 0, 0, 0])  # new successes, old successes, only new, only old
for key, ok in new.items():
    c = cells[f"{key[0]}/{key[1]}"]
    c[0] += ok
    c[1] += old[key]
    c[2] += ok and not old[key]
    c[3] += old[key] and not ok
for name, (n, o, w, l) in sorted(cells.items()):
    print(f"{name:28s} A {n:2d}  B {o:2d}  only A {w:2d}  only B {l:2d}  p = {sign_test(w, l):.3f}")
w, l = sum(c[2] for c in cells.values()), sum(c[3] for c in cells.values())
print(f"A = {a_name}, B = {b_name}; all: only A {w}, only B {l}, one-sided sign test p = {sign_test(w, l):.3f}")
