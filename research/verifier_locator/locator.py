"""A locator verifier (prototype, not library code): where is the named object and where does it go, from pixels.

The shipped PRM's expert estimate and the DP's own proposals err together horizontally (../closed_loop_17c_val/):
both see through the DP's encoders. This verifier sees the raw 128-px overhead frame instead, and is built to
extrapolate in position: a small conv net, FiLM-conditioned on the instruction, puts out two spatial-softmax
keypoints (the object to grasp, the place it goes), whose pixels map to table x, y through the camera's known
pose (a ray meets the table plane). A separate MLP head maps the tool's state and the two points to the expert's action. Both are trained
on seen scenes only; the keypoints on the scene's recorded object positions (privileged labels, training only),
the head on the expert's labels with the true points (jittered by 1 cm). At run time it reads only the frame, the
state and the words.

    python locator.py train OUT DATA_FOLDER [...] [--frames FRAMES.npz ...]   (one torch thread; set OMP)
    python locator.py head OUT DATA_FOLDER [...] --run RUN --epochs E        (a longer head, RUN's locator)
    python locator.py eval OUT DATA_FOLDER [...]                  (per-tick errors on a folder's ticks)
    python locator.py export RUN FOLDER                           (config.json + model.safetensors; H0/ is one)
    python locator.py combine OUT LOC_RUN HEAD_RUN                (LOC_RUN's locator, HEAD_RUN's head)

Shapes: B frames; image [B, 3, 128, 128] float in [0, 1]; words [B, L] int64 (0 pads); state [B, 8].
"""
import argparse, dataclasses, glob, json, os, sys, time
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from rover_drake.verifiers.prm import modeling_locator as lib
from rover_drake.verifiers.locator.configuration_locator import LocatorConfig
from rover_drake.tasks.base import Scene
from rover_drake.verifiers.locator.steering import steered_target, target_scores

TASKS = ("pick_place", "stack_bowls", "push_button")  # push_button has one point: the button is its own place
CM = 100.0  # keypoint losses in centimetres


# The model is the library's (rover_drake/verifiers/locator/modeling_locator.py); this file trains it and keeps the variants
# the screens ran (the absolute head of H0, the distance gate, the yardsticks).
CFG = LocatorConfig.from_scenario(tasks=list(TASKS))
PLANE = lib.TablePlane(CFG)
pixel_of, table_of = PLANE.pixel_of, PLANE.table_of
CROP = tuple(CFG.crop)


def word_ids(instruction):
    return lib.word_ids(instruction, CFG)


class Locator(lib.Locator):
    def __init__(self):
        super().__init__(CFG)


def head_inputs(state, points, task_idx, invariant=True, n_tasks=len(TASKS)):
    """[B, 8], [B, 2, 2], [B] -> [B, F]: the library's offsets-only inputs (invariant=True); invariant=False (the
    first head, H0) feeds the tool's and the points' absolute x, y as well."""
    if invariant:
        return lib.head_inputs(state, points, task_idx, n_tasks)                    # [B, 12 + n_tasks]
    onehot = F.one_hot(task_idx, n_tasks).float()
    rel = (points - state[:, None, :2]).flatten(1) * 10.0
    return torch.cat([state, onehot, points.flatten(1), rel], 1)                      # [B, 16 + n_tasks]


class Head(lib.LocatorHead):
    """The library's head over the first n_tasks of TASKS (the heads of H0, H1 and V1 knew two); invariant=False
    widens its first layer for H0's absolute inputs."""
    def __init__(self, width=256, invariant=True, n_tasks=len(TASKS)):
        super().__init__(dataclasses.replace(CFG, tasks=list(TASKS[:n_tasks]), head_width=width))
        self.invariant = invariant
        if not invariant:
            self.net[0] = nn.Linear(16 + n_tasks, width)
    def forward(self, state, points, task_idx):
        return self.net(head_inputs(state, points, task_idx, self.invariant, self.n_tasks))


def load_folders(folders, stride=2, images=True, current=True):
    """Every `stride`-th tick of every episode: images, words, states, actions, points, task, episode id, and whether
    the points are where the two things are now (`current`, from collect_priv.py's files) or where they started."""
    out = {k: [] for k in ("image", "words", "state", "action", "points", "task", "episode", "current")}
    eid = 0
    for folder in folders:
        for ep in sorted(glob.glob(os.path.join(folder, "episode_*/"))):
            meta = json.load(open(os.path.join(ep, "meta.json")))
            z = np.load(os.path.join(ep, "steps.npz"))
            idx = np.arange(0, int(meta["steps"]), stride)
            priv = ep.rstrip("/") + ".priv.npz"  # collect_priv.py: where the two things are at each tick
            if current and os.path.exists(priv):
                q = np.load(priv)
                pts = np.stack([q["object_xyz"][idx, :2], q["place_xyz"][idx, :2]], 1).astype(np.float32)
                out["current"].append(np.ones(len(idx), bool))
            else:  # where they started (stale once the robot has moved the object)
                pts = np.tile(true_points(Scene.from_dict(meta["scene"])), (len(idx), 1, 1))
                out["current"].append(np.zeros(len(idx), bool))
            out["image"].append(z["overhead"][idx] if images else np.zeros((len(idx), 1), np.uint8))
            out["state"].append(z["state"][idx].astype(np.float32))
            out["action"].append(np.clip(z["action"][idx, :6], -1, 1).astype(np.float32))
            n = len(idx)
            out["words"].append(np.tile(np.array(word_ids(meta["instruction"]), dtype=np.int64), (n, 1)))
            out["points"].append(pts)
            out["task"].append(np.full(n, TASKS.index(meta["task"]), dtype=np.int64))
            out["episode"].append(np.full(n, eid, dtype=np.int64)); eid += 1
    return {k: np.concatenate(v) for k, v in out.items()}


def to_image(batch_uint8):
    return torch.from_numpy(np.ascontiguousarray(batch_uint8)).permute(0, 3, 1, 2).float() / 255.0


def estimate(loc, head, image_uint8, words, state, task_idx):
    """[B, H, W, 3] uint8, [B, L], [B, 8], [B] -> ([B, 2, 2] points, [B, 6] the expert-action estimate)."""
    with torch.no_grad():
        pts = loc(to_image(image_uint8), torch.as_tensor(words))[0]
        s = torch.as_tensor(state, dtype=torch.float32)
        return pts.numpy(), head(s, pts, torch.as_tensor(task_idx)).numpy()


def split(d, frac=0.1, seed=0):
    eps = np.unique(d["episode"])
    va = np.random.default_rng(seed).choice(eps, max(1, int(len(eps) * frac)), replace=False)
    v = np.isin(d["episode"], va)
    return ~v, v


def load_frames(paths):
    """frames.py's first observations, each twice: with its own words and points, and with the counterfactual's."""
    out = {k: [] for k in ("image", "words", "state", "action", "points", "task", "episode", "current")}
    for path in paths:
        z = np.load(path)
        n = len(z["seed"])
        for text, pts in (("instruction", "points"), ("counterfactual", "cf_points")):
            out["image"].append(z["overhead"]); out["state"].append(z["state"].astype(np.float32))
            out["words"].append(np.array([word_ids(str(t)) for t in z[text]], dtype=np.int64))
            out["points"].append(z[pts].astype(np.float32))
            out["action"].append(np.full((n, 6), np.nan, np.float32))  # no label: the head does not train here
            out["task"].append(np.full(n, TASKS.index(str(z["task"])), dtype=np.int64))
            out["episode"].append(np.full(n, -1, dtype=np.int64))
            out["current"].append(np.ones(n, bool))  # first frames: nothing has moved yet
    return {k: np.concatenate(v) for k, v in out.items()}


def train(out, folders, frames, epochs, lr, batch=64):
    """Locator and head together: the keypoints on every row (the object's only at open-gripper ticks), the head
    on the rows with an expert label, fed the true points jittered by 1 cm."""
    torch.manual_seed(0)
    os.makedirs(out, exist_ok=True)
    d = load_folders(folders)
    tr, va = split(d)
    rows = {k: v[tr] for k, v in d.items()}
    if frames:
        f = load_frames(frames)
        rows = {k: np.concatenate([rows[k], f[k]]) for k in rows}
    print(f"{tr.sum()} labelled ticks and {len(rows['state']) - tr.sum()} frame rows to train on, "
          f"{va.sum()} held out", flush=True)
    loc, head = Locator(), Head()
    opt = torch.optim.AdamW(list(loc.parameters()) + list(head.parameters()), lr=lr, weight_decay=1e-4)
    idx_tr = np.arange(len(rows["state"]))
    steps = epochs * (len(idx_tr) // batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=steps, pct_start=0.05)
    log, t0, step = open(os.path.join(out, "log.jsonl"), "a"), time.time(), 0
    rng = np.random.default_rng(0)
    for ep in range(epochs):
        rng.shuffle(idx_tr)
        for i in range(0, len(idx_tr) - batch + 1, batch):
            b = np.sort(idx_tr[i:i + batch])
            pts, logatt = loc(to_image(rows["image"][b]), torch.from_numpy(rows["words"][b]))
            true = torch.from_numpy(rows["points"][b])
            state = torch.from_numpy(rows["state"][b])
            free = torch.from_numpy(object_label_holds(rows["state"][b], rows["current"][b])).float()
            err = F.smooth_l1_loss(pts * CM, true * CM, reduction="none").sum(-1) + loc.heatmap_loss(logatt, true)
            loss_loc = (err[:, 0] * free).sum() / free.sum().clamp(min=1) + err[:, 1].mean()
            act = torch.from_numpy(rows["action"][b])
            lab = ~torch.isnan(act[:, 0])
            loss_head = torch.zeros(())
            if lab.any():
                jit = true[lab] + 0.01 * torch.randn_like(true[lab])
                loss_head = F.mse_loss(head(state[lab], jit, torch.from_numpy(rows["task"][b])[lab]), act[lab])
            loss = loss_loc + 10.0 * loss_head
            opt.zero_grad(); loss.backward(); opt.step(); sched.step(); step += 1
            if step % 50 == 0:
                log.write(json.dumps({"step": step, "epoch": ep, "loc": loss_loc.item(), "head": loss_head.item(),
                                      "s": round(time.time() - t0, 1)}) + "\n"); log.flush()
        m = evaluate(loc, head, d, np.flatnonzero(va))
        m.update(epoch=ep, s=round(time.time() - t0, 1))
        print(json.dumps(m), flush=True)
        log.write(json.dumps(m) + "\n"); log.flush()
        for name in ("model.pt", f"model_e{ep}.pt"):  # the latest, and each epoch's snapshot to choose from
            torch.save({"loc": loc.state_dict(), "head": head.state_dict()}, os.path.join(out, name))


def train_head(out, run, folders, epochs, lr=1e-3, batch=128, invariant=True):
    """The head alone, longer and on more labelled ticks (no images needed): the true points jittered by 1 cm;
    the locator copied from RUN unchanged."""
    torch.manual_seed(0)
    os.makedirs(out, exist_ok=True)
    loc, _ = load(run)
    head = Head(invariant=invariant)
    d = load_folders(folders, stride=1, images=False)
    tr, va = split(d)
    S, P, T, A = (torch.from_numpy(d[k]) for k in ("state", "points", "task", "action"))
    opt = torch.optim.AdamW(head.parameters(), lr=lr, weight_decay=1e-4)
    itr = np.flatnonzero(tr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=epochs * (len(itr) // batch), pct_start=0.05)
    rng = np.random.default_rng(0)
    log = open(os.path.join(out, "log.jsonl"), "a")
    for ep in range(epochs):
        rng.shuffle(itr)
        for i in range(0, len(itr) - batch + 1, batch):
            b = itr[i:i + batch]
            jit = P[b] + 0.01 * torch.randn_like(P[b])
            loss = F.mse_loss(head(S[b], jit, T[b]), A[b])
            opt.zero_grad(); loss.backward(); opt.step(); sched.step()
        if ep % 10 == 9 or ep == epochs - 1:
            with torch.no_grad():
                e = head(S[va], P[va], T[va]).numpy()
            m = {"epoch": ep, "xy_err_true_points": float(np.linalg.norm(e[:, :2] - d["action"][va, :2], axis=1).mean()),
                 "xy_err_zero": float(np.linalg.norm(d["action"][va, :2], axis=1).mean())}
            print(json.dumps(m), flush=True); log.write(json.dumps(m) + "\n"); log.flush()
    torch.save({"loc": loc.state_dict(), "head": head.state_dict()}, os.path.join(out, "model.pt"))


def save_folder(out, loc, head):
    """A run as a checkpoint folder (config.json + model.safetensors): the library's `LocatorVerifier` format for
    an offsets-only head, which `rover-drake eval --prm` loads; H0's absolute head in this file's own format."""
    if head.invariant:
        v = lib.LocatorVerifier(dataclasses.replace(CFG, tasks=list(TASKS[:head.n_tasks])))
        v.loc.load_state_dict(loc.state_dict()); v.head.load_state_dict(head.state_dict())
        return v.save_pretrained(out)
    from safetensors.torch import save_file
    os.makedirs(out, exist_ok=True)
    tensors = {f"loc.{k}": v.contiguous() for k, v in loc.state_dict().items()}
    tensors.update({f"head.{k}": v.contiguous() for k, v in head.state_dict().items()})
    save_file(tensors, os.path.join(out, "model.safetensors"))
    json.dump({"kind": "verifier_locator", "head_invariant": False, "crop": list(CROP),
               "tasks": list(TASKS[:head.n_tasks])}, open(os.path.join(out, "config.json"), "w"), indent=1)


def load(out):
    """A checkpoint folder, a run folder (its latest model.pt), or one of a run's per-epoch model_eE.pt files."""
    if out.endswith(".pt"):
        sd = torch.load(out, weights_only=True)
    elif os.path.exists(os.path.join(out, "model.safetensors")):
        from safetensors.torch import load_file
        flat = load_file(os.path.join(out, "model.safetensors"))
        sd = {p: {k[len(p) + 1:]: v for k, v in flat.items() if k.startswith(p + ".")} for p in ("loc", "head")}
    else:  # a run folder as training leaves it
        sd = torch.load(os.path.join(out, "model.pt"), weights_only=True)
    k = sd["head"]["net.0.weight"].shape[1]  # 12 + n (offsets only) or 16 + n (absolute too), n = 2 or 3 tasks
    loc, head = Locator(), Head(invariant=k in (14, 15), n_tasks=k - (12 if k in (14, 15) else 16))
    loc.load_state_dict(sd["loc"]); head.load_state_dict(sd["head"])
    return loc.eval(), head.eval()


def evaluate(loc, head, d, idx, batch=256):
    """Median keypoint errors (cm; the object's at open-gripper ticks), and the estimate's x, y error against the
    expert's label with the located points and with the true ones."""
    loc.eval(); head.eval()
    P, E, Et = [], [], []
    for i in range(0, len(idx), batch):
        b = idx[i:i + batch]
        p, e = estimate(loc, head, d["image"][b], d["words"][b], d["state"][b], d["task"][b])
        with torch.no_grad():
            et = head(torch.from_numpy(d["state"][b]), torch.from_numpy(d["points"][b]),
                      torch.from_numpy(d["task"][b])).numpy()
        P.append(p); E.append(e); Et.append(et)
    loc.train(); head.train()
    P, E, Et = np.concatenate(P), np.concatenate(E), np.concatenate(Et)
    true, act = d["points"][idx], d["action"][idx]
    free = object_label_holds(d["state"][idx], d["current"][idx])
    ek = np.linalg.norm(P - true, axis=-1) * CM
    xy = lambda a: np.linalg.norm(a[:, :2] - act[:, :2], axis=1)
    big = np.linalg.norm(act[:, :2], axis=1) > 0.2
    cos = lambda a: float(np.median((a[big, :2] * act[big, :2]).sum(1) / np.maximum(
        np.linalg.norm(a[big, :2], axis=1) * np.linalg.norm(act[big, :2], axis=1), 1e-9)))
    return {"object_cm": float(np.median(ek[free, 0])), "place_cm": float(np.median(ek[:, 1])),
            "xy_err": float(xy(E).mean()), "xy_err_true_points": float(xy(Et).mean()),
            "xy_err_zero": float(np.linalg.norm(act[:, :2], axis=1).mean()),
            "cos_xy": cos(E), "cos_xy_true_points": cos(Et), "len_xy": float(np.linalg.norm(E[:, :2], axis=1).mean())}


def target_name(scene, role):
    """The scene object playing `role` ("object" or "place"); push_button has no place: its button is its own."""
    return scene.target.get(role, scene.target["object"])


def object_label_holds(state, current):
    """[B, 8], [B] bool -> [B] bool: where the object's label is where it is: recorded now (`current`), or only its
    start recorded and the gripper open, so the robot has not lifted it."""
    return (np.asarray(state)[:, 7] < 0.5) | np.asarray(current)


def true_points(scene):
    """[2, 2] the scene's named object's and place's initial x, y (the locator's labels; privileged)."""
    return np.array([scene.object(target_name(scene, k)).position[:2] for k in ("object", "place")],
                    dtype=np.float32)


class LocatorScorer:
    """The scorer interface of `rover_select` for ../closed_loop_17c_val/cl.py (method loc:RUN_F[_gG][_aA]): the
    candidate nearest (m_xy + f w (e_xy - m_xy), m_z, m_r), e this verifier's estimate, m the proposals' mean;
    directions point from each candidate to that target (used with mode "dg"). w = 1 without a gate; with a gate of
    G cm, w ramps from 0 to 1 as the tool's x, y distance to the point that matters now (the object while the
    gripper is open, its place once closed) grows from G to 2 G: within a few cm the located points are no better
    than the DP's own fine alignment (its wrist camera), and 1 cm is half an action unit."""
    def __init__(self, run, task, f, gate_cm=0.0, agree=None):
        torch.set_num_threads(1)
        self.loc, self.head = load(run)
        self.task, self.f, self.gate = TASKS.index(task), float(f), float(gate_cm) / CM
        self.agree = agree  # with a cosine A: no correction where m and e both move in x, y and agree to within A
    def points(self, obs):
        """[1, 2, 2] the points the head is fed: the located ones."""
        return self.loc(to_image(np.asarray(obs["overhead"])[None]), torch.tensor([word_ids(obs["instruction"])]))[0]
    @torch.no_grad()
    def pre_encode(self, obs):
        state = torch.as_tensor(np.asarray(obs["state"], np.float32)[None])
        pts = self.points(obs)
        e = self.head(state, pts, torch.tensor([self.task])).numpy()
        w = 1.0
        if self.gate > 0:
            which = 0 if float(state[0, 7]) < 0.5 else 1
            dist = float(torch.linalg.norm(pts[0, which] - state[0, :2]))
            w = float(np.clip(dist / self.gate - 1.0, 0.0, 1.0))
        return (np.clip(e[0].astype(np.float64), -1, 1), w)
    def condition(self, cache, proposals):
        e, w = cache
        m = np.asarray(proposals, dtype=np.float64)[:, :6].mean(0)
        return steered_target(m, e, self.f * w, self.agree)[0]  # the library's rule (min_move 0.2)
    def score(self, cache, actions):
        return target_scores(cache, actions)


class TruePointsScorer(LocatorScorer):
    """A yardstick: LocatorScorer with the head fed the scene's true points (privileged) instead of the located
    ones. What the head alone costs."""
    def points(self, obs):
        return torch.from_numpy(true_points(obs["privileged"]["scene"])[None])


class TrueNowScorer(LocatorScorer):
    """A yardstick for heads trained on where things are now (collect_priv.py): the head fed the named object's and
    place's current x, y (privileged) instead of the located ones."""
    def points(self, obs):
        objs, scene = obs["privileged"]["objects"], obs["privileged"]["scene"]
        return torch.tensor([[objs[target_name(scene, k)]["position"][:2] for k in ("object", "place")]],
                            dtype=torch.float32)


def mislocation_fn(run):
    """obs -> {"object": dxy, "place": dxy}: RUN's locator's error at this tick (located minus true; privileged)."""
    loc, _ = load(run)
    @torch.no_grad()
    def mislocation(obs):
        located = loc(to_image(np.asarray(obs["overhead"])[None]), torch.tensor([word_ids(obs["instruction"])]))[0]
        d = located[0].numpy().astype(np.float64) - true_points(obs["privileged"]["scene"])
        return {"object": d[0], "place": d[1]}
    return mislocation


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("cmd", choices=["train", "head", "eval", "export", "combine"]); ap.add_argument("out"); ap.add_argument("folders", nargs="+")
    ap.add_argument("--run", help="head: the run whose locator to keep")
    ap.add_argument("--absolute-head", action="store_true", help="head: also feed absolute x, y (as H0)")
    ap.add_argument("--epochs", type=int, default=8); ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--frames", nargs="*", default=[], help="frames.py files to train the locator on as well")
    a = ap.parse_args()
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    if a.cmd == "train":
        train(a.out, a.folders, a.frames, a.epochs, a.lr)
    elif a.cmd == "head":
        train_head(a.out, a.run, a.folders, a.epochs, invariant=not a.absolute_head)
    elif a.cmd == "combine":  # combine OUT LOC_RUN HEAD_RUN: one run's locator with another's head, as a run folder
        os.makedirs(a.out, exist_ok=True)
        torch.save({"loc": load(a.folders[0])[0].state_dict(), "head": load(a.folders[1])[1].state_dict()},
                   os.path.join(a.out, "model.pt"))
    elif a.cmd == "export":  # export RUN FOLDER: a run's model.pt as a checkpoint folder
        save_folder(a.folders[0], *load(a.out))
    else:
        loc, head = load(a.out)
        d = load_folders(a.folders)
        print(json.dumps(evaluate(loc, head, d, np.arange(len(d["state"]))), indent=1))
