"""Does a Diffusion Policy's overhead feature locate the block the words name? Its grounding head at the first tick
of held-out expert demonstrations, against the named block and the other one.

    python docs/results/dp_crop/grounding.py --checkpoint models/checkpoints/dp \
        --data demos_val/pick_place_seen_50100 --json docs/results/dp_crop/grounding_run10.json

Reports the head's table-plane error (cm) for the named object and its place, and how often its object estimate
lies nearer the other block than the named one (chance: about half).
"""
import argparse
import json
from pathlib import Path

import numpy as np
import torch

from rover_drake.data.reader import EpisodeDataset
from rover_drake.policies.diffusion.modeling_diffusion import GROUNDING_CENTER, GROUNDING_SCALE
from rover_drake.policies.diffusion.policy_diffusion import DiffusionPolicy
from rover_drake.policies.diffusion.train import load_demonstrations

ap = argparse.ArgumentParser()
ap.add_argument("--checkpoint", required=True)
ap.add_argument("--data", nargs="+", required=True, help="folders of pick_place expert demonstrations")
ap.add_argument("--json", required=True)
args = ap.parse_args()
torch.set_num_threads(1)
model = DiffusionPolicy.from_pretrained(args.checkpoint).model.eval()
if model.grounding is None:
    raise SystemExit(f"{args.checkpoint} has no grounding head (grounding_weight = 0)")
data = load_demonstrations(args.data, model.config, progress=False)
firsts = data.first_windows()
with torch.no_grad():
    images, state, text, _ = data.batch(firsts)
    pred = model.predict_grounding(model.encode_observations(images, state, text)).cpu().numpy()
target = data.grounding_batch(firsts)[0].numpy()
err_cm = np.linalg.norm((pred - target).reshape(-1, 2, 2), axis=-1) * 100 * GROUNDING_SCALE
# the episodes load_demonstrations read, in its order (the same reader)
metas = [ep.meta for d in args.data for ep in EpisodeDataset(d)]
if len(metas) != len(pred):
    raise SystemExit(f"{len(metas)} episodes but {len(pred)} first ticks")
nearer_other = 0
for m, p in zip(metas, pred):
    by_name = {o["name"]: o for o in m["scene"]["objects"]}
    named = by_name[m["scene"]["target"]["object"]]
    other = next(o for o in m["scene"]["objects"] if o["kind"] == "block" and o["name"] != named["name"])
    xy = p[:2] * GROUNDING_SCALE + np.asarray(GROUNDING_CENTER)
    nearer_other += int(np.linalg.norm(xy - other["position"][:2]) < np.linalg.norm(xy - named["position"][:2]))
res = {"checkpoint": args.checkpoint, "data": args.data, "episodes": len(pred),
       "object_error_cm_median": float(np.median(err_cm[:, 0])), "object_error_cm_mean": float(err_cm[:, 0].mean()),
       "place_error_cm_median": float(np.median(err_cm[:, 1])), "place_error_cm_mean": float(err_cm[:, 1].mean()),
       "object_error_over_5cm": int((err_cm[:, 0] > 5).sum()), "nearer_the_other_block": nearer_other}
print(json.dumps(res, indent=1))
Path(args.json).write_text(json.dumps(res, indent=1) + "\n")
