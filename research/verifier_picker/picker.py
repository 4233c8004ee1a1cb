"""A listwise verifier on the shipped DP's frozen features, trained where the DP and RoVer go (a prototype).

The PRM ranks candidates by distance to an expert-pose estimate, a regression that at RoVer's states barely follows
the expert's horizontal command (`../closed_loop_17c_val/shrinkage.py`), and an expert shrunk that much buys
nothing in closed loop. This verifier is trained for the choice itself: given one tick's candidates (the DP's 8
proposals, each expanded by 3 Gaussian candidates, sigma 0.1, as RoVer's random expansion), a softmax over its
per-candidate scores is fitted by cross-entropy to the candidates' closeness to the expert's action
(softmax(-d / T)). A target of that form is scale-free: it has no mean to shrink toward.

    python picker.py features OUT.npz EPISODES_DIR:PROPOSALS_DIR ...   (on-policy folders + prm-proposals output)
    python picker.py train FEATURES.npz... --out RUN                 (holds out 10% of the episodes)
    python picker.py eval RUN FEATURES.npz                           (share of the oracle's gain, held-out ticks)
    python picker.py merge OUT.npz DIR                               (rec.py's DAgger episodes -> one file)

Features: the DP's `encode_observations` of the tick's current frame (repeated over its 2 observation steps, as
the loop's verifier sees one frame), its state and instruction: `global_cond` [G]. Per candidate the scorer sees
global_cond projected to 128, the candidate's pose, its offset from the proposals' mean m, m and the proposals'
spread. One torch thread.
"""
import argparse, glob, json, os, sys
import numpy as np
import torch
from torch import nn

HERE = os.path.dirname(os.path.abspath(__file__))
DP = os.path.join(HERE, "..", "..", "..", "models", "checkpoints", "dp")
N, E, SIGMA, TEMP = 8, 3, 0.1, 0.05  # proposals, expansions per proposal, expansion sigma, target temperature


def load_dp():
    from rover_drake.policies.diffusion.modeling_diffusion import DiffusionModel
    dp = DiffusionModel.from_pretrained(DP, device="cpu").eval()
    return dp


@torch.inference_mode()
def encode(dp, overhead, wrist, state, instructions):
    """Current frames [B, H, W, 3] uint8 per camera, state [B, 8], B instructions -> global_cond [B, G]."""
    from rover_drake.policies.diffusion.modeling_diffusion import prepare_images
    to = dp.config.n_obs_steps
    imgs = {}
    for cam, x in (("overhead", overhead), ("wrist", wrist)):
        p = prepare_images(np.ascontiguousarray(x), cam, dp.config)  # [B, S, S, 3]
        imgs[cam] = p[:, None].expand(-1, to, -1, -1, -1).contiguous()
    s = torch.as_tensor(np.asarray(state, dtype=np.float32))[:, None].expand(-1, to, -1).contiguous()
    return dp.encode_observations(imgs, s, list(instructions)).float().numpy()


def features(out, pairs):
    from tqdm import tqdm
    torch.set_num_threads(1)
    dp = load_dp()
    G, P, X, T, EP = [], [], [], [], []
    tasks = {"pick_place": 0, "push_button": 1, "stack_bowls": 2}
    for k, pair in enumerate(pairs):
        ep_dir, prop_dir = pair.split(":")
        eps = sorted(p for p in glob.glob(os.path.join(ep_dir, "episode_*")) if os.path.isdir(p))
        for ep in tqdm(eps, desc=os.path.basename(ep_dir)):
            meta = json.load(open(os.path.join(ep, "meta.json")))
            z = np.load(os.path.join(ep, "steps.npz"))
            props = np.load(os.path.join(prop_dir, os.path.basename(ep) + ".npz"))["proposals"]  # [T, 8, 7]
            n = len(z["action"])
            assert props.shape[0] == n, (ep, props.shape, n)
            for a in range(0, n, 64):
                b = min(a + 64, n)
                G.append(encode(dp, z["overhead"][a:b], z["wrist"][a:b], z["state"][a:b], [meta["instruction"]] * (b - a)))
            P.append(props[:, :N]); X.append(z["action"]); T.append(np.full(n, tasks[meta["task"]]))
            EP.append(np.full(n, k * 10_000 + int(meta["index"])))
    np.savez_compressed(out, g=np.concatenate(G), proposals=np.concatenate(P).astype(np.float32),
                        expert=np.concatenate(X).astype(np.float32), task=np.concatenate(T), episode=np.concatenate(EP))
    print("wrote", out, sum(len(x) for x in X), "ticks")


class Picker(nn.Module):
    def __init__(self, g_dim, hidden=256):
        super().__init__()
        self.register_buffer("g_mean", torch.zeros(g_dim)); self.register_buffer("g_std", torch.ones(g_dim))
        self.g = nn.Sequential(nn.Linear(g_dim, 128), nn.GELU())
        self.f = nn.Sequential(nn.Linear(128 + 24, hidden), nn.GELU(), nn.Linear(hidden, hidden), nn.GELU(),
                               nn.Linear(hidden, 1))

    def forward(self, g, cands, props):
        """g [B, G], candidate poses [B, K, 6], proposal poses [B, N, 6] -> scores [B, K]."""
        m, s = props.mean(1, keepdim=True), props.std(1, keepdim=True)
        h = self.g((g - self.g_mean) / self.g_std)[:, None].expand(-1, cands.shape[1], -1)
        k = cands.shape[1]
        x = torch.cat([h, cands, cands - m, m.expand(-1, k, -1), s.expand(-1, k, -1)], dim=-1)
        return self.f(x).squeeze(-1)


def candidates(props, rng):
    """props [B, N, 7] -> candidates [B, N + N E, 6]: the proposals, then E Gaussian expansions of each, clipped."""
    p = props[..., :6]
    ex = p[:, :, None] + SIGMA * rng.standard_normal((*p.shape[:2], E, 6))
    return np.concatenate([p, np.clip(ex, -1, 1).reshape(len(p), -1, 6)], axis=1).astype(np.float32)


def load_feats(paths):
    """Feature files (PATH or PATH*K: its training ticks repeated K times) -> one dict; "repeat" per tick."""
    zs, reps = [], []
    for p in paths:
        path, _, k = p.partition("*")
        z = dict(np.load(path)); zs.append(z); reps.append(np.full(len(z["g"]), int(k or 1)))
    d = {k: np.concatenate([z[k] for z in zs]) for k in zs[0]}
    d["repeat"] = np.concatenate(reps)
    return d


def merge(out, folder):
    """rec.py's per-episode files in folder -> one features file; episode ids from the file names."""
    files = sorted(f for f in glob.glob(os.path.join(folder, "*.npz")) if not f.endswith(".tmp.npz"))
    tasks = {"pick_place": 0, "push_button": 1, "stack_bowls": 2}
    parts = []
    for f in files:
        z = dict(np.load(f))
        task, seed = os.path.basename(f)[:-4].rsplit("_", 1)
        z["episode"] = np.full(len(z["g"]), 1_000_000 + tasks[task] * 100_000 + int(seed))
        parts.append(z)
    np.savez_compressed(out, **{k: np.concatenate([z[k] for z in parts]) for k in parts[0]})
    print("wrote", out, sum(len(z["g"]) for z in parts), "ticks from", len(files), "episodes")


def split(d, seed=0, frac=0.1):
    eps = np.unique(d["episode"])
    rng = np.random.default_rng(seed)
    val = set(rng.choice(eps, max(1, int(round(frac * len(eps)))), replace=False).tolist())
    v = np.array([e in val for e in d["episode"]])
    return ~v, v


def shares(model, d, idx, seed=1):
    """Share of the oracle's gain (6-D and x, y) and follow slopes on ticks idx: the picker, consensus, the first
    proposal and two x, y yardsticks. The 6-D share, consensus and the slopes are `prm-ranking`'s (`ShareTally`)."""
    from rover_drake.eval.ranking_share import ShareTally
    rng = np.random.default_rng(seed)
    c = candidates(d["proposals"][idx], rng)
    x = np.clip(d["expert"][idx][:, :6], -1, 1)
    with torch.no_grad():
        sc = model(torch.from_numpy(d["g"][idx]), torch.from_numpy(c), torch.from_numpy(d["proposals"][idx][..., :6])).numpy()
    m = c[:, :N].mean(1, keepdims=True)
    yard = {}  # the yardsticks towardxy_F's targets: m moved F of the way to the expert in x, y
    for f in (0.5, 0.25):
        t = m.copy(); t[..., :2] += f * (x[:, None, :2] - m[..., :2])
        yard[f"yardstick xy {f:g}"] = np.linalg.norm(c - t, axis=-1).argmin(1)
    tally = ShareTally(("prm", "consensus", *yard))
    for i in range(len(c)):
        tally.add(c[i], sc[i], x[i], N, {k: int(v[i]) for k, v in yard.items()})
    summary = tally.summary()
    # the same picks again, for the share in x, y (consensus: nearest m in 6-D, as ShareTally picks it)
    picks = {"picker": sc.argmax(1), "consensus": np.linalg.norm(c - m, axis=-1).argmin(1),
             "first": np.zeros(len(c), int), **yard}
    r = np.arange(len(c))
    dxy = np.linalg.norm(c[..., :2] - x[:, None, :2], axis=-1)
    og_xy = (dxy[:, 0] - dxy.min(1)).sum()
    out = {}
    for name, p in picks.items():
        key = "prm" if name == "picker" else name
        out[name] = {"share": summary.get(f"{key}_share", 0.0), "follow": summary[f"{key}_follow"],
                     "share_xy": float((dxy[:, 0] - dxy[r, p]).sum() / og_xy)}
    return out


def train(paths, out, epochs=30, lr=1e-3, seed=0, dims="pose"):
    """dims "pose": the target is closeness in the 6-D pose; "xy": in horizontal translation only (where the
    closed-loop gain is, `../closed_loop_17c_val/`)."""
    torch.set_num_threads(1); torch.manual_seed(seed)
    d = load_feats(paths)
    tr, va = split(d)
    model = Picker(d["g"].shape[1])
    model.g_mean.copy_(torch.from_numpy(d["g"][tr].mean(0))); model.g_std.copy_(torch.from_numpy(d["g"][tr].std(0) + 1e-3))
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-2)
    rng = np.random.default_rng(seed)
    ti = np.repeat(np.flatnonzero(tr), d["repeat"][tr]); vi = np.flatnonzero(va)
    os.makedirs(out, exist_ok=True)
    best, log = -1e9, open(os.path.join(out, "metrics.jsonl"), "a")
    steps = epochs * (len(ti) // 64)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=steps, pct_start=0.05)
    for ep in range(epochs):
        model.train(); rng.shuffle(ti); tot = 0.0
        for a in range(0, len(ti) - 63, 64):
            b = ti[a:a + 64]
            c = candidates(d["proposals"][b], rng)
            x = np.clip(d["expert"][b][:, :6], -1, 1)
            sl = slice(0, 2) if dims == "xy" else slice(0, 6)
            dist = torch.from_numpy(np.linalg.norm(c[..., sl] - x[:, None, sl], axis=-1))
            target = torch.softmax(-dist / TEMP, dim=1)
            logits = model(torch.from_numpy(d["g"][b]), torch.from_numpy(c), torch.from_numpy(d["proposals"][b][..., :6]))
            loss = -(target * torch.log_softmax(logits, 1)).sum(1).mean()
            opt.zero_grad(); loss.backward(); nn.utils.clip_grad_norm_(model.parameters(), 1.0); opt.step(); sched.step()
            tot += loss.item() * len(b)
        model.eval()
        v = shares(model, d, vi)
        row = {"epoch": ep + 1, "train_loss": tot / len(ti), **{f"val_{k}": v[k] for k in v}}
        own = vi[d["episode"][vi] >= 1_000_000]  # held-out ticks of rec.py's episodes: the picker's own states
        if len(own):
            vo = shares(model, d, own)
            row.update({f"val_own_{k}": vo[k] for k in vo})
            print(f"   own states ({len(own)} ticks): picker xy {vo['picker']['share_xy']:+.0%}, consensus xy "
                  f"{vo['consensus']['share_xy']:+.0%}, yardstick xy 0.25 {vo['yardstick xy 0.25']['share_xy']:+.0%}")
        log.write(json.dumps(row) + "\n"); log.flush()
        print(f"epoch {ep + 1}: loss {row['train_loss']:.3f}; held out: picker {v['picker']['share']:+.0%} (xy "
              f"{v['picker']['share_xy']:+.0%}) follow "
              f"{'/'.join(f'{s:.2f}' for s in v['picker']['follow'])}; consensus {v['consensus']['share']:+.0%} (xy "
              f"{v['consensus']['share_xy']:+.0%})", flush=True)
        key = "share_xy" if dims == "xy" else "share"
        if v["picker"][key] > best:
            best = v["picker"][key]
            torch.save({"state": model.state_dict(), "g_dim": d["g"].shape[1], "epoch": ep + 1}, os.path.join(out, "best.pt"))
    torch.save({"state": model.state_dict(), "g_dim": d["g"].shape[1], "epoch": epochs}, os.path.join(out, "last.pt"))


def load_picker(run, which="best"):
    ck = torch.load(os.path.join(run, f"{which}.pt"), weights_only=True)
    m = Picker(ck["g_dim"]); m.load_state_dict(ck["state"]); return m.eval()


class PickerScorer:
    """The scorer interface of `rover_select` (pre_encode, condition, score) for closed-loop screening (cl.py)."""
    def __init__(self, run, which="best"):
        torch.set_num_threads(1)
        self.model, self.dp = load_picker(run, which), load_dp()
    def pre_encode(self, obs):
        g = encode(self.dp, np.asarray(obs["overhead"])[None], np.asarray(obs["wrist"])[None],
                   np.asarray(obs["state"])[None], [obs["instruction"]])
        return (g, None)
    def condition(self, cache, proposals):
        return (cache[0], np.asarray(proposals, dtype=np.float32)[None, :, :6])
    @torch.no_grad()
    def score(self, cache, actions):
        g, props = cache
        a = np.asarray(actions, dtype=np.float32)[None, :, :6]
        s = self.model(torch.from_numpy(g), torch.from_numpy(a), torch.from_numpy(props))[0].double().numpy()
        return s, np.zeros((a.shape[1], 6))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("cmd"); ap.add_argument("args", nargs="+"); ap.add_argument("--out")
    ap.add_argument("--epochs", type=int, default=30); ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--dims", default="pose", choices=["pose", "xy"])
    a = ap.parse_args()
    if a.cmd == "features":
        features(a.args[0], a.args[1:])
    elif a.cmd == "train":
        train(a.args, a.out, a.epochs, a.lr, dims=a.dims)
    elif a.cmd == "merge":
        merge(a.args[0], a.args[1])
    elif a.cmd == "eval":
        d = load_feats(a.args[1:]); _, va = split(d)
        print(json.dumps(shares(load_picker(a.args[0]), d, np.flatnonzero(va)), indent=1))
