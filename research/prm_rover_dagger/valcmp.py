"""The shipped PRM and a fine-tuned run on that run's own validation episodes (the same split as train-prm's):
the expert-pose estimate's mean 6-D distance to the expert's action, against the proposals' mean m's, per task.

    python valcmp.py WORK RUN...     (WORK: the folder with onr/, onp/, props/; from the repository root)
"""
import sys, json
from pathlib import Path
import numpy as np, torch
torch.set_num_threads(1)
from rover_drake.verifiers.prm.dataset import load_demonstrations
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
from rover_drake.verifiers.prm.train import evaluate_by_task

work, runs = Path(sys.argv[1]), sys.argv[2:]
T = ("pick_place", "push_button", "stack_bowls")
data = [work / f"{k}/{t}_seen" for t in T for k in ("onr", "onp")]
props = [work / f"props/{k}_{t}_seen" for t in T for k in ("onr", "onp")]
shipped = "models/checkpoints/prm_small"
model0 = RoVerPrm.from_pretrained(shipped)
cfg = model0.config
steps = load_demonstrations(data, subsample=1.0, seed=cfg.seed, image_size=cfg.image_size, proposals=props)
_, val = steps.split_by_episode(0.1, seed=cfg.seed)
out = {"ticks": len(val)}
m = np.clip(val.proposals[..., :6], -1, 1).mean(1)  # rover_select scores clipped proposals
expert = np.concatenate([val.batch(np.arange(i, min(i + 256, len(val))))[1] for i in range(0, len(val), 256)])
d_m = np.linalg.norm(m - expert[:, :6], axis=1)  # against the same target as the estimate's error
out["mean_of_proposals"] = {t: float(d_m[val.task == t].mean()) for t in T} | {"all": float(d_m.mean())}
for name, folder in [("shipped", shipped)] + [(r, r) for r in runs]:
    model = RoVerPrm.from_pretrained(folder)
    per = evaluate_by_task(model, val, model.config)
    out[name] = {t: per[t]["val_expert_error"] for t in (*T, "all")}
print(json.dumps(out, indent=1))
