"""bf16 vs fp32 selection agreement on the shipped prm_small over expert-episode observations (4 seeds x 5 ticks),
candidates = the expert action + N(0, sigma_base^2) pose noise, K = 24 and 192. Run: PYTHONPATH=. python3 docs/results/bench/bf16_agreement.py OUT.json"""
import json, sys, numpy as np, torch
torch.set_num_threads(1)
from rover_drake.rollout import run_expert_episode
from rover_drake.tasks import get_task
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
prm = RoVerPrm.from_pretrained("models/checkpoints/prm_small", device="cpu").eval()
task = get_task("pick_place")
sigma = float(prm.config.sigma_base)
rng = np.random.default_rng(0)
rows = []
for seed in range(4):
    res = run_expert_episode(task, seed=seed, record=True, max_steps=5)
    rec = res.record
    instr = task.sample_scene(seed, "seen").instruction
    for t in range(len(rec["action"])):
        obs = {"overhead": rec["overhead"][t], "wrist": rec["wrist"][t], "state": rec["state"][t], "instruction": instr}
        base = rec["action"][t].astype(np.float32)
        for K in (24, 192):
            acts = np.repeat(base[None], K, 0)
            acts[:, :6] += rng.normal(0, sigma, (K, 6)).astype(np.float32)
            acts = np.clip(acts, -1, 1).astype(np.float32)
            r32, _ = prm.score(prm.pre_encode(obs, dtype=torch.float32), acts, dtype=torch.float32)
            r16, _ = prm.score(prm.pre_encode(obs, dtype=torch.bfloat16), acts, dtype=torch.bfloat16)
            i32, i16 = int(r32.argmax()), int(r16.argmax())
            rk32 = r32.argsort().argsort().float(); rk16 = r16.argsort().argsort().float()
            rows.append({"seed": seed, "t": t, "K": K, "top1": i32 == i16,
                         "pearson": float(torch.corrcoef(torch.stack([r32, r16]))[0, 1]),
                         "spearman": float(torch.corrcoef(torch.stack([rk32, rk16]))[0, 1]),
                         "regret": float(r32[i32] - r32[i16]), "spread": float(r32.max() - r32.min()),
                         "max_abs_diff": float((r32 - r16).abs().max())})
summary = {}
for K in (24, 192):
    rr = [r for r in rows if r["K"] == K]
    summary[K] = {"n_obs": len(rr), "top1_agree": float(np.mean([r["top1"] for r in rr])),
                  "pearson_median": float(np.median([r["pearson"] for r in rr])),
                  "pearson_min": float(np.min([r["pearson"] for r in rr])),
                  "spearman_median": float(np.median([r["spearman"] for r in rr])),
                  "regret_mean_over_spread": float(np.mean([r["regret"] / max(r["spread"], 1e-9) for r in rr])),
                  "max_abs_reward_diff": float(np.max([r["max_abs_diff"] for r in rr]))}
out = {"summary": summary, "rows": rows}
json.dump(out, open(sys.argv[1], "w"), indent=1)
print(json.dumps(summary, indent=1))
