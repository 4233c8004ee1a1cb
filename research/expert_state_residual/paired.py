"""Paired closed-loop outcomes per scene: rule A against rule B (scenes A won / lost), from eval results.jsonl."""
import json, sys
from math import comb
def load(path, tag):
    out = {}
    for line in open(path):
        r = json.loads(line)
        out[(r["task"], r["condition"], r["seed"], r["method"] + tag)] = bool(r["success"])
    return out
R = {}
for path, tag in zip(sys.argv[1::2], sys.argv[2::2]):
    R.update(load(path, tag))
cells = sorted({k[:2] for k in R}); methods = sorted({k[3] for k in R})
print("cells", cells)
for m in methods:
    print(f"{m:24s}", sum(v for k, v in R.items() if k[3] == m), "/", sum(1 for k in R if k[3] == m))
def sign_p(w, l):
    n = w + l
    return min(1.0, 2 * sum(comb(n, i) for i in range(0, min(w, l) + 1)) / 2 ** n) if n else 1.0
for a, b in [("rover_dg+prior", "rover_dg"), ("rover_dg+prior", "base+prior"), ("rover_dg+prior", "consensus+prior"), ("rover_dg", "base+prior"), ("rover_random+prior", "rover_random")]:
    keys = [k[:3] for k in R if k[3] == a and k[:3] + (b,) in R]
    if not keys: continue
    w = sum(R[k + (a,)] and not R[k + (b,)] for k in keys); l = sum(R[k + (b,)] and not R[k + (a,)] for k in keys)
    print(f"{a} vs {b}: won {w}, lost {l} (sign test p = {sign_p(w, l):.2f})")
