"""Where the shipped PRM's expert-pose estimate e is off in translation at RoVer-DG's selections, per dim, beside
the mean m of the DP's proposals (trace.py's files; x: the scripted expert's action, clipped as executed).

    python shrinkage.py 'TRACES_GLOB'

Per dim: the mean and rms of e - x and m - x, the least-squares line of e (and m) on x (slope 1 = it follows the
expert's command, 0 = it ignores it), and the correlation of the two errors. Then, by quartile of |m - x|, the
share of m's error that e keeps (the projection of e - x on m - x over |m - x|^2) and |e - x|. Last, the same
slope for the candidate RoVer-DG executed, the first proposal and consensus's pick (nearest m in 6-D)."""
import glob, json, sys
import numpy as np

files = sorted(glob.glob(sys.argv[1]))
X, E, M, ok, picks = [], [], [], [], {"executed": [], "first proposal": [], "consensus's pick": []}
for f in files:
    d = json.load(open(f))
    for t in d["ticks"]:
        if t.get("source") != "select":
            continue
        X.append(np.clip(np.array(t["expert"][:3]), -1, 1)); E.append(np.clip(np.array(t["est"])[:3], -1, 1))
        M.append(np.array(t["cands"])[:8, :3].mean(0)); ok.append(d["result"]["success"])
        c = np.array(t["cands"])
        picks["executed"].append(c[t["chosen"], :3]); picks["first proposal"].append(c[0, :3])
        picks["consensus's pick"].append(c[np.argmin(np.linalg.norm(c[:, :6] - c[:8, :6].mean(0), axis=1)), :3])
X, E, M, ok = map(np.array, (X, E, M, ok))
print(f"{len(files)} episodes, {len(X)} selections")
for i, n in enumerate("xyz"):
    be, bm = np.polyfit(X[:, i], E[:, i], 1), np.polyfit(X[:, i], M[:, i], 1)
    de, dm = E[:, i] - X[:, i], M[:, i] - X[:, i]
    print(f"  {n}: e - x mean {de.mean():+.2f} rms {np.sqrt((de ** 2).mean()):.2f} | m - x mean {dm.mean():+.2f} rms "
          f"{np.sqrt((dm ** 2).mean()):.2f} | e = {be[0]:.2f} x {be[1]:+.2f}, m = {bm[0]:.2f} x {bm[1]:+.2f} | "
          f"corr(e - x, m - x) {np.corrcoef(de, dm)[0, 1]:+.2f}")
D, F = M - X, E - X
dm, de = np.linalg.norm(D, axis=1), np.linalg.norm(F, axis=1)
kept = (D * F).sum(1) / np.maximum((D * D).sum(1), 1e-12)
q = np.quantile(dm, [0, .25, .5, .75, 1])
for lo, hi in zip(q[:-1], q[1:]):
    s = (dm >= lo) & (dm <= hi)
    print(f"  |m - x| {lo:.2f}-{hi:.2f} ({s.sum()} selections): share of m's error kept, median {np.median(kept[s]):+.2f};"
          f" |e - x| {de[s].mean():.2f} (|m - x| {dm[s].mean():.2f})")
for flag, name in ((True, "successful"), (False, "failed")):
    s = ok == flag
    print(f"  in {name} episodes ({s.sum()} selections): |m - x| {dm[s].mean():.2f}, |e - x| {de[s].mean():.2f}, "
          f"share kept median {np.median(kept[s]):+.2f}")
print("  slope on x, per dim x / y / z: " + "; ".join(
    f"{k} " + " / ".join(f"{np.polyfit(X[:, i], np.array(v)[:, i], 1)[0]:.2f}" for i in range(3)) for k, v in picks.items()))
