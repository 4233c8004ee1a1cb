"""Trace one closed-loop episode: per fresh selection, the proposals, the chosen candidate, the expert, the PRM estimate."""
import sys, json, numpy as np, torch
torch.set_num_threads(1)
from rover_drake.rollout.settings import LoopSettings, make_loop, make_verifier
from rover_drake.rollout.episode import run_episode
from rover_drake.verifiers.reference import expert_action, OracleScorer, ConsensusScorer
task, cond, method, seed, out = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5]
import os
ck = os.path.abspath("models/checkpoints/dp")
common = dict(task=task, condition=cond, policy="dp", policy_checkpoint=ck, privileged=True)
if method == "base":
    s = LoopSettings(**common, rover=False, N=1, M=0); scorer = None
else:
    s = LoopSettings(**common, rover=True, N=8, M=24, mode="dg" if method == "rover_dg" else "random", prm_dtype="fp32")
    scorer = {"oracle": lambda: OracleScorer(task), "consensus": lambda: ConsensusScorer(8)}.get(method, lambda: None)()
prm, _ = make_verifier(LoopSettings(**common, prm_dtype="fp32"))
loop, notes = make_loop(s, scene_seed=seed, prm=scorer if scorer is not None else (prm if method != "base" else None))
rec = []
def on_tick(k, lp, context):
    obs = lp.diagram.GetOutputPort("observation").Eval(context)
    ex = expert_action(lp.task, obs)
    cache = prm.pre_encode(obs)
    e = None if getattr(cache, "expert", None) is None else np.asarray(cache.expert).reshape(-1).tolist()
    r = {"k": k, "expert": ex.tolist(), "est": e, "state": np.asarray(obs["state"]).tolist()}
    if method != "base":
        d = lp.diagram.GetOutputPort("diagnostics").Eval(context)
        r.update(source=d.source, action=np.asarray(d.action).tolist())
        if d.source == "select":
            r.update(cands=np.asarray(d.candidates).tolist(), rewards=np.asarray(d.rewards).tolist(), chosen=int(d.chosen), parents=np.asarray(d.parents).tolist())
    else:
        act = lp.diagram.GetOutputPort("action").Eval(context) if lp.diagram.HasOutputPort("action") else None
        r["action"] = None if act is None else np.asarray(act).tolist()
    priv = obs.get("privileged") or {}
    r["priv_keys"] = list(priv.keys()) if k == 0 else None
    rec.append(r)
res = run_episode(loop, seed=seed, on_tick=on_tick)
json.dump({"result": res.as_dict(), "ticks": rec}, open(out, "w"), default=lambda o: np.asarray(o).tolist() if hasattr(o, "shape") else str(o))
print(method, seed, res.as_dict().get("success"), res.as_dict().get("steps"))
