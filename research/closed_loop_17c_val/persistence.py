"""How much of the DP's own translation error the shipped PRM's estimate keeps, and whether the rest persists from
one fresh selection to the next (trace.py's files; one selection = one 4-tick chunk).

    python persistence.py 'TRACES_GLOB'
"""
import glob, json, sys
import numpy as np

files = sorted(glob.glob(sys.argv[1]))
per_file = []
for f in files:
    rows = [(np.clip(np.array(t["expert"][:3]), -1, 1), np.clip(np.array(t["est"])[:3], -1, 1),
             np.array(t["cands"])[:8, :3].mean(0)) for t in json.load(open(f))["ticks"] if t.get("source") == "select"]
    per_file.append([(m - x, e - x) for x, e, m in rows])
D = np.array([d for rows in per_file for d, _ in rows]); E = np.array([e for rows in per_file for _, e in rows])
beta = float(np.sum(D * E) / np.sum(D * D))  # least squares: e - x = beta (m - x) + residual
print(f"{len(files)} episodes, {len(D)} selections: |m - x| {np.linalg.norm(D, axis=1).mean():.3f}, "
      f"|e - x| {np.linalg.norm(E, axis=1).mean():.3f}; e - x = {beta:.2f} (m - x) + a residual of mean length "
      f"{np.linalg.norm(E - beta * D, axis=1).mean():.3f}")
rng = np.random.default_rng(0)
cos = {"residual": [], "e - x": [], "m - x": [], "fresh N(0, 0.5^2) noise": []}
for rows in per_file:
    series = {"residual": [e - beta * d for d, e in rows], "e - x": [e for d, e in rows], "m - x": [d for d, e in rows],
              "fresh N(0, 0.5^2) noise": [rng.normal(0, 0.5, 3) for _ in rows]}
    for k, v in series.items():
        cos[k] += [a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-9) for a, b in zip(v[:-1], v[1:])]
print("cosine with the next selection's: " + ", ".join(f"{k} {np.mean(v):+.2f}" for k, v in cos.items()))
