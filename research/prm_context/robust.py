"""At recorded expert-state ticks: the 6-D error to the expert of the proposals' mean, coordinate median,
geometric median, medoid and a trimmed mean."""
import glob, os, numpy as np
def geomed(p, it=50):
    y = p.mean(0)
    for _ in range(it):
        d = np.maximum(np.linalg.norm(p - y, axis=1), 1e-9); w = 1 / d; y = (w[:, None] * p).sum(0) / w.sum()
    return y
for demos, props in [(f"p29/demos/{t}_seen", f"p29/props17c/{t}_seen") for t in ("pick_place", "push_button", "stack_bowls")]:
    rows = []
    for f in sorted(glob.glob(props + "/*.npz")):
        P = np.clip(np.load(f)["proposals"][..., :6], -1, 1)
        A = np.clip(np.load(f"{demos}/{os.path.basename(f)[:-4]}/steps.npz")["action"][:, :6], -1, 1)
        for p, a in zip(P, A):
            d = np.linalg.norm(p[:, None] - p[None], axis=2).sum(1)
            srt = np.sort(p, axis=0)
            ests = [p.mean(0), np.median(p, 0), geomed(p), p[d.argmin()], srt[2:-2].mean(0), p[0]]
            rows.append([np.linalg.norm(e - a) for e in ests])
    r = np.array(rows).mean(0)
    print(f"{demos:26s} mean {r[0]:.3f} median {r[1]:.3f} geomedian {r[2]:.3f} medoid {r[3]:.3f} trim2 {r[4]:.3f} first {r[5]:.3f}")
