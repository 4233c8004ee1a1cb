"""The proposals' mean error on a train-prm run's validation episodes (the same split): argv: onp(0/1)"""
import sys, os, numpy as np
from rover_drake.data.reader import EpisodeDataset
with_onp = sys.argv[1] == "1"
pairs = [(f"p29/demos/{t}_seen", f"p29/props17c/{t}_seen") for t in ("pick_place", "push_button", "stack_bowls")] + \
        [(f"p17/prm_demos/{t}_seen", f"p17/props16a/{t}_seen") for t in ("pick_place", "push_button", "stack_bowls")]
if with_onp:
    pairs += [(f"p17/onp/{t}_seen", f"p17/props_onp/{t}_seen") for t in ("pick_place", "push_button", "stack_bowls")]
eps = [(ep, props) for d, props in pairs for ep in EpisodeDataset(d).labelled()]
ids = np.arange(len(eps))
rng = np.random.default_rng(0)
n_val = min(max(1, int(round(0.1 * len(ids)))), len(ids) - 1)
val = set(rng.choice(ids, size=n_val, replace=False).tolist())
errs = {}
for i in sorted(val):
    ep, props = eps[i]
    p = np.load(f"{props}/{os.path.basename(str(ep.path))}.npz")["proposals"]
    a = ep.arrays()["action"]
    e = np.linalg.norm(np.clip(p[..., :6], -1, 1).mean(1) - np.clip(a[:, :6], -1, 1), axis=1)
    errs.setdefault(str(ep.meta["task"]), []).append(e)
allv = np.concatenate([np.concatenate(v) for v in errs.values()])
print({k: round(float(np.concatenate(v).mean()), 3) for k, v in errs.items()}, "all", round(float(allv.mean()), 3), len(allv))
