"""Does the PRM's choice move less than the proposals? RoVer-DG at M = 0 (choose 1 of the DP's 8 chunks); per
selection tick: the translation norm of the chosen candidate, the first proposal, the proposals' mean and the
expert's action, and Spearman of the PRM's reward with minus the translation norm and with closeness to the expert.

    python shrink.py pick_place 50100,50102,50109,50104 shrink_pp.json
"""
import json, sys
import numpy as np
import torch
torch.set_num_threads(1)
from rover_drake.rollout.settings import LoopSettings, make_loop, make_policy, make_verifier
from rover_drake.rollout.episode import run_episode
from rover_drake.stats import spearman
from rover_drake.tasks import get_task

task_name = sys.argv[1]; seeds = [int(s) for s in sys.argv[2].split(",")]; out = sys.argv[3]
st = LoopSettings(task=task_name, condition="seen", policy="dp", rover=True, N=8, M=0, privileged=True)
task = get_task(task_name)
policy, _ = make_policy(st, task)
prm, _ = make_verifier(st)
rows = []
for seed in seeds:
    loop, _ = make_loop(st, seed, prm=prm, policy=policy)
    ticks = []
    def hook(k, loop, context):
        diag = loop.diagram.GetOutputPort("diagnostics").Eval(context)
        if diag.source != "select" or len(diag.rewards) < 2:
            return
        obs = loop.diagram.GetOutputPort("observation").Eval(context)
        e = expert_action(task, obs)
        c = np.asarray(diag.candidates)
        tn = np.linalg.norm(c[:, :3], axis=1)
        ticks.append(dict(chosen=int(diag.chosen), n_chosen=float(tn[diag.chosen]), n_first=float(tn[0]),
                          n_mean=float(np.linalg.norm(c[:, :3].mean(0))), n_avg=float(tn.mean()),
                          n_expert=float(np.linalg.norm(np.clip(e[:3], -1, 1))),
                          rho_norm=spearman(np.asarray(diag.rewards), -tn),
                          rho_expert=spearman(np.asarray(diag.rewards), -np.linalg.norm(c[:, :6] - np.clip(e[:6], -1, 1), axis=1))))
    res = run_episode(loop, seed, on_tick=hook)
    rows.append(dict(seed=seed, success=bool(res.success), steps=res.steps, ticks=ticks))
    m = {k: float(np.nanmean([t[k] for t in ticks])) for k in ticks[0] if k != "chosen"}
    print(seed, res.success, res.steps, {k: round(v, 3) for k, v in m.items()}, flush=True)
json.dump(rows, open(out, "w"))
