"""The shipped DP's grounding head at the first tick of the same scenes, beside each episode's failure class.

    python docs/results/dp_failures/first_tick_grounding.py --classes docs/results/dp_failures/pp_seen_val.jsonl \
        --json docs/results/dp_failures/first_tick_grounding.json

Per seed: the head's estimate of the named block's xy, its error, and whether it lies nearer the other block
(the test of docs/results/dp_crop/grounding.py, here on the rendered first observation of the closed-loop scene).
Then a 2 x 2 table: grounding right / wrong against the episode's class wrong_block / other.
"""
import argparse
import json
from pathlib import Path

import numpy as np
import torch

from rover_drake.policies.diffusion.modeling_diffusion import GROUNDING_CENTER, GROUNDING_SCALE
from rover_drake.rollout.settings import LoopSettings, make_loop, make_policy
from rover_drake.tasks import get_task

ap = argparse.ArgumentParser()
ap.add_argument("--classes", type=Path, required=True, help="failures.py output")
ap.add_argument("--json", type=Path, required=True)
args = ap.parse_args()
torch.set_num_threads(1)
rows = sorted((json.loads(line) for line in args.classes.read_text().splitlines() if line.strip()),
              key=lambda r: r["seed"])
settings = LoopSettings(task="pick_place", condition="seen", policy="dp", rover=False)
policy, _ = make_policy(settings, get_task("pick_place"))
out = []
for r in rows:
    loop, _ = make_loop(settings, scene_seed=r["seed"], policy=policy)
    context = loop.create_context(r["seed"])
    obs = loop.diagram.GetOutputPort("observation").Eval(context)
    model = policy.model
    with torch.no_grad():
        images, state, text = policy._prepare(obs)
        pred = model.predict_grounding(model.encode_observations(images, state, [text]))[0].numpy()
    xy = pred[:2] * GROUNDING_SCALE + np.asarray(GROUNDING_CENTER)
    scene = loop.scene
    named = scene.object(scene.target["object"])
    other = next(o for o in scene.objects if o.kind == "block" and o.name != named.name)
    d_named = float(np.linalg.norm(xy - named.position[:2]))
    d_other = float(np.linalg.norm(xy - other.position[:2]))
    out.append({"seed": r["seed"], "class": r["class"], "grounding_wrong": d_other < d_named,
                "error_cm": 100 * d_named, "blocks_apart_cm": 100 * float(np.linalg.norm(
                    np.subtract(named.position[:2], other.position[:2])))})
    print(out[-1], flush=True)
table = {f"{'wrong' if g else 'right'}_grounding/{'wrong_block' if c else 'other'}":
         sum(o["grounding_wrong"] == g and (o["class"] == "wrong_block") == c for o in out)
         for g in (False, True) for c in (False, True)}
res = {"episodes": len(out), "table": table, "rows": out}
print(json.dumps(table))
args.json.write_text(json.dumps(res, indent=1) + "\n")
