# Shares of the oracle's gain of selection rules that mix the PRM with the proposals' mean (argv: dumps of dump.py).
import sys, numpy as np
P = 6
def load(f):
    z = np.load(f); return {k: z[k] for k in z.files}
def shares(z, score_fn, tasks=("pick_place", "push_button", "stack_bowls")):
    out = {}
    d = np.linalg.norm(z["cand"][:, :, :P] - np.clip(z["expert"][:, None, :P], -1, 1), axis=2)
    pick = score_fn(z)
    gain = d[:, 0] - d[np.arange(len(d)), pick]
    og = d[:, 0] - d.min(1)
    for t in tasks + ("all",):
        m = np.ones(len(d), bool) if t == "all" else z["task"] == t
        out[t] = gain[m].sum() / og[m].sum()
    return out
def mean_p(z): return z["cand"][:, :8, :P].mean(1)
def sq(z, c): return ((z["cand"][:, :, :P] - c[:, None]) ** 2).sum(2)
rules = {
    "prm": lambda z: z["rew"].argmax(1),
    "consensus": lambda z: sq(z, mean_p(z)).argmin(1),
    "e_only": lambda z: sq(z, z["e"]).argmin(1),
}
for lam in (0.25, 0.5, 1, 2, 4):
    rules[f"prm-{lam}cons"] = (lambda l: lambda z: (z["rew"] - l * sq(z, mean_p(z)) / (2 * z["tau"] ** 2)).argmax(1))(lam)
for a in (0.3, 0.5, 0.7):
    rules[f"blend{a}"] = (lambda a: lambda z: sq(z, a * mean_p(z) + (1 - a) * z["e"]).argmin(1))(a)
files = sys.argv[1:]
zs = [load(f) for f in files]
print("tau", zs[0]["tau"], "ticks", [len(z["t"]) for z in zs])
for r, fn in rules.items():
    row = []
    for z in zs:
        s = shares(z, fn); row.append(" / ".join(f"{100*v:+.0f}" for v in s.values()))
    print(f"{r:>14}: " + "  |  ".join(row))
