"""Which block does each rule head for at the first tick? pick_place scenes, the rendered first observation:
the scripted expert's action x, the shipped PRM's expert-pose estimate e, the mean m of the DP's 8 proposals, the
PRM's and the oracle's picks among RoVer-DG's 32 candidates. A rule "heads for" the block whose xy direction from
the tool is nearer (in angle) to its translation's xy.

    python grounding.py CONDITION FIRST_SEED COUNT OUT.jsonl [PRM]   (from the repository root; resumable; PRM: a
    checkpoint folder instead of the shipped one)
"""
import sys, os, json
import numpy as np
from multiprocessing import Pool
COND, FIRST, COUNT, OUT = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
PRM = {"prm": os.path.abspath(sys.argv[5])} if len(sys.argv) > 5 else {}
CK = os.path.abspath("models/checkpoints/dp")

def one(seed):
    import torch
    torch.set_num_threads(1)
    from rover_drake.rollout.settings import LoopSettings, make_loop, make_verifier
    from rover_drake.rollout.episode import run_episode
    from rover_drake.verifiers.reference import expert_action
    s = LoopSettings(task="pick_place", condition=COND, policy="dp", policy_checkpoint=CK, privileged=True,
                     rover=True, N=8, M=24, mode="dg", prm_dtype="fp32", **PRM)
    prm, _ = make_verifier(s)
    loop, _ = make_loop(s, scene_seed=seed, prm=prm)
    out = {}
    def on_tick(k, lp, context):
        if k:
            return
        obs = lp.diagram.GetOutputPort("observation").Eval(context)
        d = lp.diagram.GetOutputPort("diagnostics").Eval(context)
        c = np.asarray(d.candidates)[:, :6]
        x = np.clip(expert_action(lp.task, obs)[:6], -1, 1)
        e = np.asarray(prm.pre_encode(obs).expert, dtype=float).reshape(-1)[:6]
        scene = lp.scene
        blocks = {o.name: np.asarray(obs["privileged"]["objects"][o.name]["position"])[:2]
                  for o in scene.objects if o.name.startswith("block")}
        named = scene.target["object"]
        tool = np.asarray(obs["state"])[:2]
        vec = {"expert": x, "estimate": e, "mean": c[:8].mean(0), "first": c[0],
               "prm_pick": c[int(np.argmax(d.rewards))], "oracle_pick": c[int(np.argmin(np.linalg.norm(c - x, axis=1)))]}
        def heads(v):
            ang = {n: np.arccos(np.clip(np.dot(v[:2], b - tool) / (np.linalg.norm(v[:2]) * np.linalg.norm(b - tool) + 1e-12), -1, 1)) for n, b in blocks.items()}
            return min(ang, key=ang.get) == named
        out.update({"seed": seed, **{f"{k}_named": bool(heads(v)) for k, v in vec.items()},
                    "expert_xy_norm": float(np.linalg.norm(x[:2]))})
    run_episode(loop, seed=seed, max_steps=1, on_tick=on_tick)
    return out

if __name__ == "__main__":
    done = {json.loads(l)["seed"] for l in open(OUT)} if os.path.exists(OUT) else set()
    todo = [s for s in range(FIRST, FIRST + COUNT) if s not in done]
    with Pool(2, maxtasksperchild=4) as pool, open(OUT, "a") as f:
        for row in pool.imap_unordered(one, todo):
            f.write(json.dumps(row) + "\n"); f.flush()
    rows = [json.loads(l) for l in open(OUT)]
    for k in ("expert", "estimate", "mean", "first", "prm_pick", "oracle_pick"):
        print(f"{k:>12} heads for the named block in {sum(r[k + '_named'] for r in rows)} of {len(rows)}")
