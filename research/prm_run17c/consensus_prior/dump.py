"""Per-tick dump of prm-ranking's candidate sets on the shipped DP's proposals (argv: SEED OUT.npz FOLDER...):
the candidates, the shipped PRM's rewards (as trained and its reward head alone), its expert-pose estimate e and
tau, the expert action. The same draws as `rover-drake prm-ranking --proposals dp --seed SEED`."""
import sys, numpy as np, torch
from rover_drake.data import EpisodeDataset
from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
from rover_drake.eval.action_analysis import first_actions, policy_observation
from rover_drake.rollout.settings import LoopSettings, make_policy
from rover_drake.systems.values import PrmHandle
from rover_drake.tts import TtsConfig, rover_select
from rover_drake.interfaces import POSE_DIM
torch.set_num_threads(1)
seed = int(sys.argv[1]); out = sys.argv[2]; folders = sys.argv[3:]
prm = RoVerPrm.from_pretrained("models/checkpoints/prm_small", dtype="fp32")
source, _ = make_policy(LoopSettings(policy="dp"), None)
n = 8
config = TtsConfig(num_proposals=n, num_expansions=n * 3, mode="random", expansion_sigma=0.1)
rng = np.random.default_rng(seed)
rec = {k: [] for k in ("cand", "rew", "head", "e", "expert", "task", "seed", "t")}
for f in folders:
    for ep in EpisodeDataset(f):
        arrays = ep.arrays(); task = str(ep.meta["task"])
        for t in range(0, len(ep), 2):
            expert = np.asarray(arrays["action"][t], dtype=np.float64)
            obs = policy_observation(arrays, t, ep.instruction, source.n_obs_steps)
            props = first_actions(source, obs, n, rng)
            cache = prm.pre_encode(policy_observation(arrays, t, ep.instruction, 1))
            handle = PrmHandle(prm, cache)
            res = rover_select(props, handle.score, config, rng)
            prm.set_score_form("head")
            with torch.no_grad():
                head, _ = prm.score(cache, torch.as_tensor(res.candidates, dtype=torch.float32))
            prm.set_score_form(None)
            rec["cand"].append(res.candidates); rec["rew"].append(res.rewards); rec["head"].append(np.asarray(head))
            rec["e"].append(cache.expert.float().numpy().reshape(-1)); rec["expert"].append(expert)
            rec["task"].append(task); rec["seed"].append(int(ep.meta["seed"])); rec["t"].append(t)
        print(f, ep.meta["seed"], len(rec["t"]), flush=True)
np.savez(out, tau=float(prm.estimate_log_tau.exp()),
         **{k: np.asarray(v) for k, v in rec.items()})
