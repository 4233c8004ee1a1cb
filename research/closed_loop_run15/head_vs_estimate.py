"""How much of the PRM's reward is its estimate term? RoVer-DG at M = 0 on the shipped DP and PRM; per episode it
prints the mean, over selection ticks, of the spread (std across the tick's candidates) of the reward head and of
the estimate term -|a - e|^2 / (2 tau^2) (e: the PRM's regression of the expert's pose action). The loop ranks
by the head alone: RoVer-DG at M = 0 with `--prm-score head`, run here before the eval option existed.

    python head_vs_estimate.py pick_place 50100,50101,...,50119 head_vs_estimate_pp_m0.json
"""
import json, sys
import numpy as np
import torch
torch.set_num_threads(1)
from rover_drake.interfaces import POSE_DIM
from rover_drake.rollout.settings import LoopSettings, make_loop, make_policy, make_verifier
from rover_drake.rollout.episode import run_episode
from rover_drake.tasks import get_task

task_name, seeds, out = sys.argv[1], [int(s) for s in sys.argv[2].split(",")], sys.argv[3]
st = LoopSettings(task=task_name, condition="seen", policy="dp", rover=True, N=8, M=0, privileged=True)
task = get_task(task_name)
policy, _ = make_policy(st, task)
prm, _ = make_verifier(st)
print("tau", float(prm.estimate_log_tau.exp()), flush=True)


class HeadOnly:
    def __init__(self, prm):
        self.prm, self.config = prm, prm.config
        self.spread = []

    def pre_encode(self, obs):
        return self.prm.pre_encode(obs)

    def score(self, cache, actions):
        r, d = self.prm.score(cache, actions)
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32))
        est = self.prm._estimate_reward(a[:, :POSE_DIM], cache.expert)
        head = r - est
        self.spread.append((float(head.std()), float(est.std())))
        return head, d


wrapped = HeadOnly(prm)
rows = []
for seed in seeds:
    loop, _ = make_loop(st, seed, prm=wrapped, policy=policy)
    res = run_episode(loop, seed)
    rows.append(dict(seed=seed, success=bool(res.success), steps=res.steps))
    sp = np.mean(wrapped.spread, axis=0)
    print(seed, res.success, res.steps, "std head %.3f est %.3f" % tuple(sp), flush=True)
json.dump(rows, open(out, "w"))
