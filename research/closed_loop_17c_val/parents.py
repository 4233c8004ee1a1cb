"""Per rule, on the candidate sets RoVer-DG scored in closed loop (trace.py's files): how far its pick is from the
expert's action in translation and in rotation, its (6-D) share of the oracle's gain over the first proposal, and the
same share for the parent proposal whose chunk then runs the next 3 ticks.

    python parents.py 'TRACES_GLOB'
"""
import glob, json, sys
import numpy as np

T = np.r_[1, 1, 1, 0, 0, 0.0]  # translation dims of the 6-D pose
RULES = {
    "first proposal": lambda c, r, x, e, m: 0,
    "PRM (executed)": lambda c, r, x, e, m: int(np.argmax(r)),
    "consensus": lambda c, r, x, e, m: int(np.argmin(np.linalg.norm(c - m, axis=1))),
    "nearest (e_t, m_r)": lambda c, r, x, e, m: int(np.argmin(np.linalg.norm(c - np.r_[e[:3], m[3:]], axis=1))),
    "rotation prior 100": lambda c, r, x, e, m: int(np.argmax(r - 100 * ((c[:, 3:] - m[3:]) ** 2).sum(1))),
    "toward_0.25": lambda c, r, x, e, m: int(np.argmin(np.linalg.norm(c - (m + 0.25 * (x - m)), axis=1))),
    "towardt_0.5": lambda c, r, x, e, m: int(np.argmin(np.linalg.norm(c - (m + 0.5 * T * (x - m)), axis=1))),
    "towardr_0.5": lambda c, r, x, e, m: int(np.argmin(np.linalg.norm(c - (m + 0.5 * (1 - T) * (x - m)), axis=1))),
    "oracle": lambda c, r, x, e, m: int(np.argmin(np.linalg.norm(c - x, axis=1))),
}
rows = []
for f in sorted(glob.glob(sys.argv[1])):
    for t in json.load(open(f))["ticks"]:
        if t.get("source") == "select":
            rows.append((np.array(t["cands"])[:, :6], np.array(t["rewards"]), np.clip(np.array(t["expert"][:6]), -1, 1),
                         np.clip(np.array(t["est"])[:6], -1, 1), np.array(t["parents"])))
gain_all = sum(np.linalg.norm(c - x, axis=1)[0] - np.linalg.norm(c - x, axis=1).min() for c, r, x, e, p in rows)
gain_8 = sum(np.linalg.norm(c[:8] - x, axis=1)[0] - np.linalg.norm(c[:8] - x, axis=1).min() for c, r, x, e, p in rows)
print(f"{len(rows)} selections; the PRM's pick is an expansion at "
      f"{np.mean([np.argmax(r) >= 8 for c, r, x, e, p in rows]):.0%} of them")
print("| rule | translation error | rotation error | share, executed first action | share, parent proposal | parent's translation error |")
print("|---|---|---|---|---|---|")
for name, rule in RULES.items():
    te, re, tp, g, gp = [], [], [], 0.0, 0.0
    for c, r, x, e, p in rows:
        i = rule(c, r, x, e, c[:8].mean(0))
        par = i if i < 8 else int(p[i])
        d = np.linalg.norm(c - x, axis=1)
        te.append(np.linalg.norm(c[i, :3] - x[:3])); re.append(np.linalg.norm(c[i, 3:] - x[3:]))
        tp.append(np.linalg.norm(c[par, :3] - x[:3]))
        g += d[0] - d[i]; gp += d[0] - d[par]
    print(f"| {name} | {np.mean(te):.3f} | {np.mean(re):.3f} | {g / gain_all:+.0%} | {gp / gain_8:+.0%} | {np.mean(tp):.3f} |")
M = np.array([c[:8].mean(0) for c, r, x, e, p in rows]); X = np.array([x for c, r, x, e, p in rows])
E = np.array([e for c, r, x, e, p in rows])
print(f"estimate e: translation error {np.linalg.norm(E[:, :3] - X[:, :3], axis=1).mean():.3f}, rotation "
      f"{np.linalg.norm(E[:, 3:] - X[:, 3:], axis=1).mean():.3f}; the proposals' mean m: "
      f"{np.linalg.norm(M[:, :3] - X[:, :3], axis=1).mean():.3f}, {np.linalg.norm(M[:, 3:] - X[:, 3:], axis=1).mean():.3f}")
