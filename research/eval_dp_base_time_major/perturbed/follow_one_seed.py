# Follows one stack_bowls/seen scene under one form (argv: tm|pt SEED), evaluating the other form at every call;
# writes diag_<form>_<seed>.npz (both forms' actions, the observed states). Run at commit 6669a5a.
import copy, sys, numpy as np, torch, dataclasses
from rover_drake.rollout.episode import run_episode
from rover_drake.rollout.settings import LoopSettings, make_loop, make_policy
torch.set_num_threads(1)
form, seed = sys.argv[1], int(sys.argv[2])
settings = LoopSettings(task="stack_bowls", condition="seen", policy="dp", rover=False, dp_time_major=(form == "tm"))
policy, _ = make_policy(settings, None)
other = policy.with_time_major(form != "tm")
log = []
orig = policy.predict_action
class Wrap:
    def __init__(self, p): self.p = p
    def __getattr__(self, k): return getattr(self.p, k)
    def predict_action(self, obs, n, rng):
        r2 = copy.deepcopy(rng)
        a = self.p.predict_action(obs, n, rng); b = other.predict_action(obs, n, r2)
        log.append(dict(a=a, b=b, state=np.asarray(obs["state"]).copy(), t=obs.get("time")))
        return a
loop, _ = make_loop(settings, scene_seed=seed, policy=Wrap(policy))
res = run_episode(loop, seed=seed, record=True)
print(form, seed, "success", res.success, "steps", res.steps)
np.savez(f"diag_{form}_{seed}.npz", a=np.array([l["a"] for l in log]), b=np.array([l["b"] for l in log]),
         state=np.array([l["state"] for l in log]), act=np.asarray(res.record["action"]) if res.record else 0,
         st=np.asarray(res.record["state"]) if res.record else 0)
