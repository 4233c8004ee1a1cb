"""Per-tick share of the oracle's gain of each rule, on the candidate sets RoVer-DG scored in closed loop."""
import glob, json, sys
import numpy as np
files = sorted(glob.glob(sys.argv[1]))
tot = {}; ticks = 0
for f in files:
    for t in json.load(open(f))["ticks"]:
        if t.get("source") != "select":
            continue
        c = np.array(t["cands"])[:, :6]; r = np.array(t["rewards"]); x = np.clip(np.array(t["expert"][:6]), -1, 1)
        d = np.linalg.norm(c - x, axis=1); m = c[:8].mean(0)
        picks = {"prm": int(np.argmax(r)), "consensus": int(np.argmin(np.linalg.norm(c - m, axis=1))), "oracle": int(np.argmin(d))}
        for fr in (0.25, 0.5):
            picks[f"toward_{fr}"] = int(np.argmin(np.linalg.norm(c - (m + fr * (x - m)), axis=1)))
        for k, i in picks.items():
            tot[k] = tot.get(k, 0.0) + d[0] - d[i]
        ticks += 1
print(len(files), "episodes,", ticks, "ticks")
for k in ("prm", "consensus", "toward_0.25", "toward_0.5", "oracle"):
    print(f"{k:>12}: {tot[k] / tot['oracle']:+.0%} of the oracle's gain")
