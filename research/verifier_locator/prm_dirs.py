"""The shipped PRM's expert estimate e at the same recorded ticks that per_tick_val.json scores the locator on:
its x, y error and median direction cosine against the expert's label where abs(x_xy) > 0.2.

    python prm_dirs.py VAL_FOLDER [...]      (every second tick, as locator.py eval reads them)
"""
import json, sys
import numpy as np
import torch

torch.set_num_threads(1)
from locator import load_folders
from rover_drake.rollout.settings import LoopSettings, make_verifier

out = {}
for folder in sys.argv[1:]:
    d = load_folders([folder])
    import glob, os
    texts = [json.load(open(os.path.join(ep, "meta.json")))["instruction"]
             for ep in sorted(glob.glob(os.path.join(folder, "episode_*/")))]
    task = "pick_place" if "pick_place" in folder else "stack_bowls"
    prm = make_verifier(LoopSettings(task=task, condition="seen", policy="dp", rover=True, prm_dtype="fp32"))[0]
    E = []
    # the wrist frames are needed too: reload them per episode
    for ep_i, ep in enumerate(sorted(glob.glob(os.path.join(folder, "episode_*/")))):
        z = np.load(os.path.join(ep, "steps.npz"))
        for t in range(0, len(z["state"]), 2):
            obs = {"overhead": z["overhead"][t], "wrist": z["wrist"][t], "state": z["state"][t].astype(np.float64),
                   "instruction": texts[ep_i]}
            E.append(np.asarray(prm.pre_encode(obs).expert, dtype=np.float64).reshape(-1)[:6])
    E, act = np.clip(np.array(E), -1, 1), d["action"]
    big = np.linalg.norm(act[:, :2], axis=1) > 0.2
    cos = (E[big, :2] * act[big, :2]).sum(1) / np.maximum(np.linalg.norm(E[big, :2], axis=1) * np.linalg.norm(act[big, :2], axis=1), 1e-9)
    out[os.path.basename(folder.rstrip("/"))] = {"xy_err": float(np.linalg.norm(E[:, :2] - act[:, :2], axis=1).mean()),
                                                 "cos_xy": float(np.median(cos)),
                                                 "len_xy": float(np.linalg.norm(E[:, :2], axis=1).mean())}
    print(json.dumps(out), flush=True)
json.dump(out, open("per_tick_val_prm.json", "w"), indent=1)
