"""Per-tick horizontal direction of m (the proposals' mean) and e (the shipped PRM's expert estimate) against the
expert's x, from dirs.jsonl (cl.py method logdir: consensus choosing, 10 seeds per cell; translation x, y, z kept).

    python directions.py dirs.jsonl
"""
import json, sys
import numpy as np

rows = [json.loads(l) for l in open(sys.argv[1])]
print("| cell | selections | xy error of m / e | median cos(., x) in x, y where abs(x_xy) > 0.2: m / e | e nearer x than m | mean abs(x_xy) / abs(m_xy) / abs(e_xy) |")
print("|---|---|---|---|---|---|")
for cell in dict.fromkeys(r["cell"] for r in rows):
    R = [r for r in rows if r["cell"] == cell]
    m, e, x = (np.clip(np.array([r[k] for r in R])[:, :2], -1, 1) for k in "mex")
    n = lambda a: np.linalg.norm(a, axis=1)
    big = n(x) > 0.2
    cos = lambda a: np.median((a[big] * x[big]).sum(1) / np.maximum(n(a[big]) * n(x[big]), 1e-9))
    em, ee = n(m - x), n(e - x)
    print(f"| {cell} | {len(R)} | {em.mean():.2f} / {ee.mean():.2f} | {cos(m):.2f} / {cos(e):.2f} | "
          f"{(ee < em).mean():.0%} | {n(x).mean():.2f} / {n(m).mean():.2f} / {n(e).mean():.2f} |")
