"""DAgger for the picker: closed-loop episodes with a picker RUN choosing (K = 32, random expansion), recording at each
fresh selection its features, the 8 proposals it saw and the scripted expert's action (the label). One .npz per
episode in OUT (resumable), in picker.py's features layout; 2 worker processes.

    python rec.py RUN OUT TASKS FIRST_SEED COUNT [CONDITION]   (from the repository root; TASKS: pick_place,...;
                                                                CONDITION: seen unless given)
"""
import json, os, sys
from multiprocessing import Pool
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
RUN, OUT = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
TASKS = sys.argv[3].split(",")
SEEDS = range(int(sys.argv[4]), int(sys.argv[4]) + int(sys.argv[5]))
CONDITION = sys.argv[6] if len(sys.argv) > 6 else "seen"
TASK_ID = {"pick_place": 0, "push_button": 1, "stack_bowls": 2}


def one(key):
    import torch
    torch.set_num_threads(1)
    from picker import PickerScorer
    from rover_drake.verifiers.reference import expert_action
    from rover_drake.rollout.episode import run_episode
    from rover_drake.rollout.settings import LoopSettings, make_loop
    from rover_drake.tasks import get_task
    task, seed = key
    path = os.path.join(OUT, f"{task}_{seed}.npz")
    if os.path.exists(path):
        return None
    T = get_task(task)

    class Recording(PickerScorer):
        def __init__(self, run):
            super().__init__(run)
            self.rows = []  # (features, proposals, expert action) per fresh selection
        def pre_encode(self, obs):
            g, _ = super().pre_encode(obs)
            return (g, None, expert_action(T, obs))
        def condition(self, cache, proposals):
            g, _, ex = cache
            p = np.asarray(proposals, dtype=np.float32)
            self.rows.append((g[0], p[:, :7], ex[:7]))
            return (g, p[None, :, :6])

    scorer = Recording(RUN)
    s = LoopSettings(task=task, condition=CONDITION, policy="dp", policy_checkpoint=os.path.abspath("models/checkpoints/dp"),
                     privileged=True, rover=True, N=8, M=24, mode="random")
    loop, _ = make_loop(s, scene_seed=seed, prm=scorer)
    r = run_episode(loop, seed=seed).as_dict()
    g, p, x = (np.stack(v) for v in zip(*scorer.rows))
    tmp = path + ".tmp.npz"
    np.savez_compressed(tmp, g=g, proposals=p, expert=x.astype(np.float32), task=np.full(len(g), TASK_ID[task]),
                        episode=np.full(len(g), 1_000_000 + TASK_ID[task] * 100_000 + seed))
    os.replace(tmp, path)
    return {"task": task, "condition": CONDITION, "seed": seed, "success": bool(r["success"]), "steps": r.get("steps"), "selections": len(g)}


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    todo = [(t, s) for s in SEEDS for t in TASKS]
    with Pool(2, maxtasksperchild=4) as pool, open(os.path.join(OUT, "episodes.jsonl"), "a") as f:
        for row in pool.imap_unordered(one, todo):
            if row is not None:
                f.write(json.dumps(row) + "\n"); f.flush()
