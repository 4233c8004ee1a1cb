"""What the head needs to see: the held-out x, y error of heads trained on collect_priv.py's episodes (10% of the
episodes held out), fed the points where the two things started or where they are now, with the finger gap and the
yaw still to turn for the grasp (both privileged) as extra inputs. Prints one JSON line per head.

    python head_inputs.py ONP_ROOT '{"name": "initial", "current": false}' '{"name": "now", "current": true}' ...
"""
import sys, json, glob, os
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np, torch, torch.nn as nn, torch.nn.functional as F
from locator import load_folders, split, head_inputs, TASKS
from rover_drake.tasks.base import Scene
from rover_drake.tasks import catalog
from rover_drake.tasks.expert_math import grasp_yaw, wrap_angle
torch.set_num_threads(1)
folders = sorted(glob.glob(os.path.join(sys.argv[1], "pick_place_seen_*")) +
                 glob.glob(os.path.join(sys.argv[1], "stack_bowls_seen_*")))  # the two tasks with a grasp
def extras(folders):
    rows = []
    for folder in folders:
        for ep in sorted(glob.glob(os.path.join(folder, "episode_*/"))):
            meta = json.load(open(ep + "meta.json")); sc = Scene.from_dict(meta["scene"])
            st = np.load(ep + "steps.npz")["state"]; q = np.load(ep.rstrip("/") + ".priv.npz")
            o = sc.object(sc.target["object"])
            sym = catalog.BLOCK_SYMMETRY[o.shape] if o.kind == "block" else catalog.BOWL_SMALL_SYMMETRY
            for s, w, oy in zip(st, q["gripper_width"], q["object_yaw"]):
                dy = wrap_angle(grasp_yaw(float(oy), sym, float(s[5])) - float(s[5]))
                rows.append([w * 10, dy, abs(dy)])
    return np.asarray(rows, np.float32)
X = torch.from_numpy(extras(folders))
data = {c: load_folders(folders, stride=1, images=False, current=c) for c in (False, True)}
def run(name, current, cols, epochs=60, width=256, seed=0):
    torch.manual_seed(seed)
    d = data[current]; tr, va = split(d)
    S, P, T, A = (torch.from_numpy(d[k]) for k in ("state", "points", "task", "action"))
    k = head_inputs(S[:1], P[:1], T[:1]).shape[1] + len(cols)
    net = nn.Sequential(nn.Linear(k, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU(),
                        nn.Linear(width, width), nn.ReLU(), nn.Linear(width, 6))
    f = lambda b, jit: net(torch.cat([head_inputs(S[b], P[b] + jit, T[b]), X[b][:, cols]], 1))
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=1e-4)
    itr = np.flatnonzero(tr); rng = np.random.default_rng(0)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, 1e-3, total_steps=epochs * (len(itr) // 128), pct_start=0.05)
    for ep in range(epochs):
        rng.shuffle(itr)
        for i in range(0, len(itr) - 127, 128):
            b = itr[i:i + 128]
            loss = F.mse_loss(f(b, 0.01 * torch.randn_like(P[b])), A[b])
            opt.zero_grad(); loss.backward(); opt.step(); sched.step()
    vi = np.flatnonzero(va)
    with torch.no_grad(): e = f(vi, 0).numpy()
    a, s, t = d["action"][vi], d["state"][vi], d["task"][vi]
    err = np.linalg.norm(e[:, :2] - a[:, :2], axis=1)
    out = {"name": name, "train_rows": int(tr.sum()), "val_xy": round(float(err.mean()), 3),
           "zero": round(float(np.linalg.norm(a[:, :2], axis=1).mean()), 3)}
    for task in (0, 1):
        for cl in (0, 1):
            m = (t == task) & ((s[:, 7] > 0.5) == cl)
            out[f"{TASKS[task][:2]}_{'cl' if cl else 'op'}"] = round(float(err[m].mean()), 3)
    print(json.dumps(out), flush=True)
for spec in sys.argv[2:]:
    kw = json.loads(spec); run(kw.pop("name"), kw.pop("current"), kw.pop("cols", []), **kw)
