"""Where the proposals' mean misses the expert at expert states, and what a verifier would have to see to beat it.

    python residual.py OUT_DIR TRAIN.npz VAL.npz [VAL.npz ...]

Reads dumps of `../prm_run17c/consensus_prior/dump.py` (per tick: the 32 candidates of prm-ranking's draw, the
shipped PRM's rewards, its expert-pose estimate e, the expert's action). Per task it reports, on each VAL dump,
the share of the oracle's gain (6-D, and 5-D without the yaw step drz) of:
  prm        the shipped PRM's argmax;
  consensus  the candidate nearest the mean m of the 8 proposals;
  fused      the candidate nearest m + w * (e - m), w per task and pose dimension fitted by least squares on
             TRAIN (training seeds), so nothing is fitted on the measured ticks;
  prior      the PRM's reward under a consensus prior of those weights, (1 - w) / w per dimension (what
             `ConsensusPrior` with a prior file computes; the library's fit, `rover-drake fit-consensus-prior`,
             draws its own proposals, so its weights differ a little from these);
  yaw@exp    consensus given the expert's own drz, a yardstick: what knowing only the yaw step's sign is worth.
Also the per-dimension RMS error of m and e, the correlation of their errors, and the share of the oracle's gain
that sits on ticks where m's drz is off by more than 0.5. Writes residual.json, residual.txt, residual.png.
"""
import json
import sys
from pathlib import Path

import numpy as np

TASKS = ("pick_place", "push_button", "stack_bowls")
NUM_PROPOSALS = 8
DIMS = ("dx", "dy", "dz", "drx", "dry", "drz")


def load(path):
    z = np.load(path)
    c = z["cand"][:, :, :6].astype(np.float64)
    return dict(c=c, a=np.clip(z["expert"][:, :6], -1, 1), m=c[:, :NUM_PROPOSALS].mean(1),
                e=z["e"][:, :6].astype(np.float64), rew=z["rew"], task=z["task"], tau=float(z["tau"]))


def nearest(D, target, dims=slice(None)):
    return np.linalg.norm(D["c"][:, :, dims] - target[:, None, dims], axis=2).argmin(1)


def share(D, pick, mask, dims=slice(None)):
    """sum(d_base - d_pick) / sum(d_base - d_oracle) over the masked ticks, d the distance to the expert."""
    d = np.linalg.norm(D["c"][mask][:, :, dims] - D["a"][mask][:, None, dims], axis=2)
    return float((d[:, 0] - d[np.arange(len(d)), pick[mask]]).sum() / (d[:, 0] - d.min(1)).sum())


def fit_weights(D):
    """Per task, per dimension: the least-squares w in a - m = w (e - m), clipped to [0, 1]."""
    out = {}
    for t in TASKS:
        k = D["task"] == t
        x, y = (D["e"] - D["m"])[k], (D["a"] - D["m"])[k]
        out[t] = np.clip((x * y).sum(0) / (x * x).sum(0), 0.0, 1.0)
    return out


def rules(D, w):
    fused = D["m"] + np.stack([w[t] for t in D["task"]]) * (D["e"] - D["m"])
    lam = np.stack([(1 - w[t]) / np.maximum(w[t], 1e-3) for t in D["task"]])
    prior = (D["rew"] - (lam[:, None] * (D["c"] - D["m"][:, None]) ** 2).sum(2) / (2 * D["tau"] ** 2)).argmax(1)
    m_yaw = D["m"].copy()
    m_yaw[:, 5] = D["a"][:, 5]
    return {"prm": D["rew"].argmax(1), "consensus": nearest(D, D["m"]), "fused": nearest(D, fused),
            "prior": prior, "yaw@exp": nearest(D, m_yaw)}


def main(out, train, vals):
    T = load(train)
    w = fit_weights(T)
    res = {"train": train, "weights_on_e": {t: np.round(w[t], 3).tolist() for t in TASKS}, "val": {}}
    lines = [f"fused weights on e (fitted on {Path(train).name}, {len(T['a'])} ticks), per {', '.join(DIMS)}:"]
    lines += [f"  {t}: " + " ".join(f"{v:.2f}" for v in w[t]) for t in TASKS]
    for p in vals:
        D = load(p)
        r = {"ticks": {t: int((D["task"] == t).sum()) for t in TASKS}, "share_6d": {}, "share_5d": {}}
        lines.append(f"\n{Path(p).name}: ticks " + " / ".join(str(v) for v in r["ticks"].values())
                     + "   share 6-D pick / push / stack | 5-D (no drz) pick / push / stack")
        for name, pick in rules(D, w).items():
            s6 = [share(D, pick, D["task"] == t) for t in TASKS]
            s5 = [share(D, pick, D["task"] == t, slice(0, 5)) for t in TASKS]
            r["share_6d"][name], r["share_5d"][name] = dict(zip(TASKS, s6)), dict(zip(TASKS, s5))
            lines.append(f"  {name:10s} " + " ".join(f"{100*v:+5.0f}" for v in s6) + "   | "
                         + " ".join(f"{100*v:+5.0f}" for v in s5))
        r["rms_m"], r["rms_e"], r["corr_errors"], r["yaw_miss"] = {}, {}, {}, {}
        for t in TASKS:
            k = D["task"] == t
            em, ee = (D["a"] - D["m"])[k], (D["a"] - D["e"])[k]
            r["rms_m"][t] = np.sqrt((em ** 2).mean(0)).round(3).tolist()
            r["rms_e"][t] = np.sqrt((ee ** 2).mean(0)).round(3).tolist()
            r["corr_errors"][t] = [round(float(np.corrcoef(em[:, i], ee[:, i])[0, 1]), 2) for i in range(6)]
            d = np.linalg.norm(D["c"][k] - D["a"][k][:, None], axis=2)
            gain = d[:, 0] - d.min(1)
            miss = np.abs(em[:, 5]) > 0.5
            share_miss = round(float(gain[miss].sum() / gain.sum()), 3)
            r["yaw_miss"][t] = {"ticks": int(miss.sum()), "share_of_oracle_gain": share_miss}
            row = lambda v, f: " ".join(format(x, f) for x in v)  # noqa: E731
            lines.append(f"  {t}: rms m {row(r['rms_m'][t], '.3f')} | rms e {row(r['rms_e'][t], '.3f')} | corr "
                         f"{row(r['corr_errors'][t], '+.2f')} | drz of m off > 0.5 on {miss.sum()} ticks, "
                         f"{100 * share_miss:.0f}% of the oracle's gain")
        res["val"][Path(p).name] = r
    out = Path(out)
    (out / "residual.json").write_text(json.dumps(res, indent=1) + "\n")
    (out / "residual.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    plot(res, out / "residual.png")


def plot(res, path):
    """Left: each rule's 6-D share (mean over the dumps, whiskers min-max). Right: per dump, each rule's share
    minus consensus's on the same candidates (above 0: it beats consensus there)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = ("prm", "consensus", "fused", "prior", "yaw@exp")
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    ax = axes[0]
    for j, name in enumerate(names):
        v = np.array([[r["share_6d"][name][t] for t in TASKS] for r in res["val"].values()]) * 100
        x = np.arange(len(TASKS)) + (j - 2) * 0.16
        ax.bar(x, v.mean(0), 0.16, label=name)
        ax.errorbar(x, v.mean(0), yerr=[v.mean(0) - v.min(0), v.max(0) - v.mean(0)], fmt="none", c="k", lw=1)
    ax.axhline(0, c="k", lw=0.5)
    ax.set_xticks(range(len(TASKS)), TASKS)
    ax.set_ylabel("share of the oracle's gain, %")
    ax.set_title(f"6-D share, mean of {len(res['val'])} draws (min-max)", fontsize=10)
    ax.legend(fontsize=8)
    ax = axes[1]
    for j, (name, c) in enumerate((("prm", "tab:blue"), ("fused", "tab:green"), ("prior", "tab:red"))):
        for i, t in enumerate(TASKS):
            d = [100 * (r["share_6d"][name][t] - r["share_6d"]["consensus"][t]) for r in res["val"].values()]
            ax.scatter(np.full(len(d), i + (j - 1) * 0.22), d, c=c, s=18, label=name if i == 0 else None)
    ax.axhline(0, c="k", lw=0.8)
    ax.set_xticks(range(len(TASKS)), TASKS)
    ax.set_ylabel("share minus consensus's, points")
    ax.set_title("per draw, against consensus on the same candidates", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
