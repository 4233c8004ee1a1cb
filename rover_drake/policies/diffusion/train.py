"""Training the Diffusion Policy base on demonstrations (`rover-drake train-policy`).

    rover-drake train-policy --data demos/pick_place demos/push_button demos/stack_bowls --out runs/dp
    rover-drake train-policy ... --resume                        # continue from RUN/last, exactly
    rover-drake train-policy ... --rollout-every 10 --rollout-episodes 6   # closed-loop success in the log

Samples are windows of To observations and Tp (horizon) actions, one per tick of the episode as the current
observation; at the episode edges the first observation and the last action are repeated (a window may start
To-1 ticks before the episode, and its actions run past the end with the last one repeated). Validation holds out
whole episodes. AdamW, linear warmup then cosine decay, gradient clipping, an EMA of the weights (the EMA model is what is evaluated and saved as model.safetensors).

The run folder holds `last/` (written atomically after every epoch: config.json, model.safetensors = EMA weights,
online.safetensors = the raw weights, optimizer state, trainer_state.json with the epoch, step, LR-scheduler and
EMA state), `final/` (the EMA model, loadable with `DiffusionPolicy.from_pretrained`), `metrics.jsonl` (one line
per epoch: train/val loss, lr, seconds, and rollout success when run) and `curves.png`. The random streams
(shuffling, augmentation, diffusion noise and timesteps) are seeded from (seed, epoch), so `--resume` draws
exactly what the uninterrupted run would have.

Rollouts (`--rollout-every K`, wired by the command in `rover_drake/rollout/train_policy.py`): R closed-loop
episodes of the EMA policy on validation seeds in the real station, through the same loop and PolicySystem (with
its To-step history) that the evaluation uses. A monitoring metric with few episodes, not an evaluation.
"""

from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch

from rover_drake.checkpoints import (CONFIG_NAME, TRAINER_STATE_NAME, WEIGHTS_NAME, CheckpointError, atomic_folder,
                                     check_state_dict, load_optimizer, load_tensors, log_epoch, read_jsonl,
                                     save_optimizer, save_tensors)

from rover_drake.interfaces import CAMERAS

from .configuration_diffusion import DiffusionConfig
from .modeling_diffusion import GROUNDING_SCALE, DiffusionModel, grounding_targets, prepare_images
from .policy_diffusion import DiffusionPolicy

LAST, FINAL, LOG_NAME, PLOT_NAME = "last", "final", "metrics.jsonl", "curves.png"
ONLINE_NAME = "online.safetensors"


# ----------------------------------------------------------------------------- data
@dataclass
class WindowData:
    """All ticks of some episodes in memory (images already resized) and the training windows over them."""

    overhead: np.ndarray  # [M, S, S, 3] uint8, every tick of every episode, episode after episode
    wrist: np.ndarray  # [M, S, S, 3] uint8
    state: np.ndarray  # [M, 8] float32
    action: np.ndarray  # [M, 7] float32
    starts: np.ndarray  # [E] first tick of each episode in the arrays above
    lengths: np.ndarray  # [E] ticks per episode
    instructions: list[str]
    sources: list[tuple[str, str]]  # (task, condition) per episode
    config: DiffusionConfig
    grounding: np.ndarray | None = None  # [E, 4] float32 per episode: named object and place xy (grounding_targets)
    # per episode: the instruction naming another object ("" where the task has none) and that object's
    # grounding targets (grounding_counterfactual)
    counterfactual: list[str] | None = None
    counterfactual_grounding: np.ndarray | None = None  # [E, 4] float32
    windows: np.ndarray = field(init=False)  # [W, 2]: (episode, first tick of the window; may be negative)

    def __post_init__(self) -> None:
        cfg = self.config
        pad_before = cfg.n_obs_steps - 1
        rows = []
        for e, length in enumerate(self.lengths):
            # Every tick is the current observation (index To-1) of one window. Chi et al. stop Ta-1 ticks past
            # the last full horizon, which on episodes not much longer than the horizon (push_button: 8-12 ticks,
            # Tp = 16) left the last ~Tp-Ta ticks of every episode, where the press, the release and the place
            # happen, out of training altogether.
            rows += [(e, s) for s in range(-pad_before, int(length) - cfg.n_obs_steps + 1)]
        self.windows = np.asarray(rows, dtype=np.int64).reshape(-1, 2)

    def __len__(self) -> int:
        return len(self.windows)

    @property
    def num_episodes(self) -> int:
        return len(self.lengths)

    def batch(self, idx: Sequence[int]) -> tuple[dict[str, torch.Tensor], torch.Tensor, list[str], torch.Tensor]:
        """Windows `idx` -> images uint8 `[B, To, S, S, 3]` per camera, state `[B, To, 8]`, B instructions,
        actions `[B, Tp, 7]`; ticks outside the episode repeat its first / last tick."""
        cfg = self.config
        w = self.windows[np.asarray(idx)]
        ep, first = w[:, 0], w[:, 1]
        length, base = self.lengths[ep][:, None], self.starts[ep][:, None]
        t = first[:, None] + np.arange(cfg.horizon)[None]  # [B, Tp] episode-relative ticks
        ticks = base + np.clip(t, 0, length - 1)  # [B, Tp] rows of the arrays
        obs_ticks = ticks[:, : cfg.n_obs_steps]  # [B, To]
        images = {cam: torch.from_numpy(getattr(self, cam)[obs_ticks]) for cam in CAMERAS}
        return (images, torch.from_numpy(self.state[obs_ticks]), [self.instructions[e] for e in ep],
                torch.from_numpy(self.action[ticks]))

    def is_first_window(self, idx: Sequence[int]) -> np.ndarray:
        """`[B]` bool: whether each window has its episode's first tick as the current observation."""
        return self.windows[np.asarray(idx), 1] == -(self.config.n_obs_steps - 1)

    def first_windows(self) -> np.ndarray:
        """`[E]` the index of each episode's first window."""
        return np.flatnonzero(self.is_first_window(np.arange(len(self))))

    def grounding_batch(self, idx: Sequence[int]) -> tuple[torch.Tensor, torch.Tensor] | None:
        """Windows `idx` -> their episodes' grounding targets `[B, 4]` and a mask `[B]` that keeps the first windows
        only: there the arm is at home, so nothing but the words says which object is meant (later its motion
        does). None when these episodes carry no grounding targets."""
        if self.grounding is None:
            return None
        idx = np.asarray(idx)
        return (torch.from_numpy(self.grounding[self.windows[idx, 0]]),
                torch.from_numpy(self.is_first_window(idx).astype(np.float32)))

    def counterfactual_batch(self, idx: Sequence[int]) -> tuple[np.ndarray, list[str], torch.Tensor] | None:
        """Windows `idx` -> those that are first windows of an episode with a counterfactual (positions in `idx`),
        their rewritten instructions and targets `[b, 4]`; None when there are none."""
        if self.counterfactual is None:
            return None
        idx = np.asarray(idx)
        ep = self.windows[idx, 0]
        keep = np.flatnonzero(self.is_first_window(idx) & np.array([bool(self.counterfactual[e]) for e in ep]))
        if not len(keep):
            return None
        return (keep, [self.counterfactual[e] for e in ep[keep]],
                torch.from_numpy(self.counterfactual_grounding[ep[keep]]))

    def subset(self, episodes: Sequence[int]) -> "WindowData":
        episodes = list(episodes)
        rows = np.concatenate([np.arange(self.starts[e], self.starts[e] + self.lengths[e]) for e in episodes]) \
            if episodes else np.zeros(0, dtype=np.int64)
        lengths = self.lengths[episodes] if episodes else np.zeros(0, dtype=np.int64)
        return WindowData(self.overhead[rows], self.wrist[rows], self.state[rows], self.action[rows],
                          np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64) if episodes else lengths,
                          lengths, [self.instructions[e] for e in episodes], [self.sources[e] for e in episodes],
                          self.config, None if self.grounding is None else self.grounding[episodes],
                          None if self.counterfactual is None else [self.counterfactual[e] for e in episodes],
                          None if self.counterfactual is None else self.counterfactual_grounding[episodes])

    def split_by_episode(self, val_fraction: float, seed: int = 0) -> tuple["WindowData", "WindowData"]:
        """Hold out whole episodes (at least one when there are two or more and val_fraction > 0)."""
        if not 0.0 <= val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
        e = self.num_episodes
        order = np.random.default_rng(seed).permutation(e)
        n_val = 0 if val_fraction == 0 or e < 2 else min(e - 1, max(1, int(round(val_fraction * e))))
        return self.subset(sorted(order[n_val:])), self.subset(sorted(order[:n_val]))


def window_data_from_arrays(episodes: Sequence[dict[str, Any]], config: DiffusionConfig,
                            prepared: bool = False) -> WindowData:
    """Episodes given as dicts of arrays (`overhead`, `wrist` [T, H, W, 3] uint8, `state` [T, 8], `action` [T, 7])
    plus `instruction` (and optional `task`, `condition`, and `grounding` [4]: all episodes or none; and, with
    grounding, optional `counterfactual` = (instruction naming another object, its grounding targets [4]) or None).
    `prepared`: the images already went through `prepare_images` (as `load_demonstrations` does)."""
    if not episodes:
        raise ValueError("no episodes to train on")
    with_grounding = ["grounding" in ep for ep in episodes]
    grounding = None
    if any(with_grounding):
        if not all(with_grounding):
            raise ValueError(f"{with_grounding.count(False)} of {len(episodes)} episodes lack grounding targets: "
                             "give them for all episodes or none")
        grounding = np.stack([np.asarray(ep["grounding"], dtype=np.float32).reshape(4) for ep in episodes])
        if not np.all(np.isfinite(grounding)):
            raise ValueError("the demonstrations' grounding targets contain NaN or inf")
    counterfactual = counterfactual_grounding = None
    if any(ep.get("counterfactual") is not None for ep in episodes):
        if grounding is None:
            raise ValueError("counterfactual grounding targets need the episodes' grounding targets too")
        pairs = [ep.get("counterfactual") or ("", np.zeros(4, np.float32)) for ep in episodes]
        counterfactual = [str(text) for text, _ in pairs]
        counterfactual_grounding = np.stack([np.asarray(g, dtype=np.float32).reshape(4) for _, g in pairs])
        if not np.all(np.isfinite(counterfactual_grounding)):
            raise ValueError("the counterfactual grounding targets contain NaN or inf")
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("overhead", "wrist", "state", "action")}
    lengths, instr, sources = [], [], []
    for i, ep in enumerate(episodes):
        for k in cols:
            if k not in ep:
                raise ValueError(f"episode {i} lacks {k!r}")
        length = len(ep["action"])
        for k in cols:
            if len(ep[k]) != length:
                raise ValueError(f"episode {i}: {k} has {len(ep[k])} ticks but action has {length}")
        for cam in CAMERAS:
            frames = np.asarray(ep[cam], dtype=np.uint8)
            cols[cam].append(frames if prepared else prepare_images(frames, cam, config).numpy())
        cols["state"].append(np.asarray(ep["state"], dtype=np.float32))
        cols["action"].append(np.asarray(ep["action"], dtype=np.float32))
        lengths.append(length)
        instr.append(str(ep["instruction"]))
        sources.append((str(ep.get("task", "")), str(ep.get("condition", ""))))
    lengths = np.asarray(lengths, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    arrays = {k: np.concatenate(v) for k, v in cols.items()}
    for k in ("state", "action"):
        if not np.all(np.isfinite(arrays[k])):
            raise ValueError(f"the demonstrations' {k} contain NaN or inf")
    return WindowData(arrays["overhead"], arrays["wrist"], arrays["state"], arrays["action"], starts, lengths,
                      instr, sources, config, grounding, counterfactual, counterfactual_grounding)


def load_demonstrations(dirs: Sequence[str | Path], config: DiffusionConfig, progress: bool = True) -> WindowData:
    """Read every kept episode under each folder (rover_drake/data format) and prepare (crop, resize) its images
    once."""
    from tqdm.auto import tqdm

    from rover_drake.data.reader import EpisodeDataset

    episodes = []
    for d in dirs:
        ds = EpisodeDataset(d)
        for ep in tqdm(ds, desc=f"loading {d}", disable=not progress, leave=False):
            a = ep.arrays()
            episodes.append({"overhead": prepare_images(a["overhead"], "overhead", config).numpy(),
                             "wrist": prepare_images(a["wrist"], "wrist", config).numpy(),
                             "state": a["state"], "action": a["action"], "instruction": ep.instruction,
                             "task": ep.meta["task"], "condition": ep.meta["condition"]})
            if config.grounding_weight > 0:
                if "scene" not in ep.meta:
                    raise ValueError(f"{ep.path}/meta.json has no scene, which grounding_weight > 0 needs "
                                     "(episodes written by `rover-drake collect` have one)")
                episodes[-1]["grounding"] = grounding_targets(ep.meta["scene"])
                if config.grounding_counterfactual:
                    episodes[-1]["counterfactual"] = counterfactual_targets(ep.meta["task"], ep.meta["scene"])
    if not episodes:
        raise ValueError(f"no episodes found in {', '.join(map(str, dirs))}")
    return window_data_from_arrays(episodes, config, prepared=True)


def counterfactual_targets(task: str, scene: dict) -> tuple[str, np.ndarray] | None:
    """A recorded scene's counterfactual (`Task.counterfactual`): the instruction naming the other object and the
    grounding targets with that object named (the place unchanged); None where the task has none."""
    from rover_drake.tasks import get_task
    from rover_drake.tasks.base import Scene

    rewrite = get_task(task).counterfactual(Scene.from_dict(scene))
    if rewrite is None:
        return None
    text, other = rewrite
    return text, grounding_targets({**scene, "target": {**scene["target"], "object": other}})


# ----------------------------------------------------------------------------- EMA and schedule
class Ema:
    """EMA of a model's parameters: decay = min(max_decay, 1 - (1 + step)^-power); buffers are copied."""

    def __init__(self, model: DiffusionModel, power: float, max_decay: float, step: int = 0):
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.power, self.max_decay, self.step = power, max_decay, step

    def decay(self) -> float:
        return min(self.max_decay, max(0.0, 1.0 - (1.0 + self.step) ** -self.power))

    @torch.no_grad()
    def update(self, model: DiffusionModel) -> None:
        d = self.decay()
        for e, p in zip(self.model.parameters(), model.parameters()):
            e.lerp_(p.detach(), 1.0 - d)
        for e, b in zip(self.model.buffers(), model.buffers()):
            e.copy_(b)
        self.step += 1


def lr_lambda(config: DiffusionConfig, total_steps: int):
    """Linear warmup over `warmup_steps`, then cosine decay to 0 at `total_steps` (or constant)."""
    warm = config.warmup_steps

    def f(step: int) -> float:
        if step < warm:
            return (step + 1) / warm
        if config.lr_schedule == "constant":
            return 1.0
        progress = min(1.0, (step - warm) / max(1, total_steps - warm))
        return 0.5 * (1.0 + math.cos(math.pi * progress))

    return f


def epoch_order(config: DiffusionConfig, epoch: int, n: int, bs: int, steps: int, firsts: np.ndarray) -> np.ndarray:
    """The window indices of one epoch's batches, `steps * bs` long: a permutation of the `n` windows, seeded by
    (seed, epoch), whose last round(start_window_fraction * bs) of each batch are random first windows (`firsts`)."""
    order = np.random.default_rng([config.seed, epoch]).permutation(n)
    k = int(round(config.start_window_fraction * bs))
    if k == 0 or len(firsts) == 0:
        return order
    pick = np.random.default_rng([config.seed, epoch, 1]).integers(0, len(firsts), (steps, k))
    order = order[:steps * bs].reshape(steps, bs)
    order[:, bs - k:] = np.asarray(firsts)[pick]
    return order.reshape(-1)


def make_optimizer(model: DiffusionModel, config: DiffusionConfig) -> torch.optim.AdamW:
    decay, no_decay = [], []
    for p in model.parameters():
        (decay if p.ndim >= 2 else no_decay).append(p)  # no decay on biases and norm scales
    # The fused kernel: one pass over all tensors, 4-6x faster than the per-tensor loop on the CPU (measured: 28 ms
    # against 124 ms a step for the default model, 7 against 44 for `tiny`), the same update.
    return torch.optim.AdamW([{"params": decay, "weight_decay": config.weight_decay},
                              {"params": no_decay, "weight_decay": 0.0}], lr=config.lr, betas=config.betas,
                             fused=model.device.type in ("cpu", "cuda"))


# ----------------------------------------------------------------------------- evaluation
@torch.no_grad()
def validation_loss(model: DiffusionModel, data: WindowData, batch_size: int, seed: int = 12345) -> float:
    """Mean DDPM loss over every validation window with fixed noise and timesteps (no augmentation)."""
    if len(data) == 0:
        return float("nan")
    was = model.training
    model.eval()
    gen = torch.Generator(device=model.device).manual_seed(seed)
    total = 0.0
    try:
        for s in range(0, len(data), batch_size):
            idx = np.arange(s, min(s + batch_size, len(data)))
            images, state, text, actions = data.batch(idx)
            # one fixed stream: the same noise and timesteps every epoch, so the curve is comparable
            total += float(model.compute_loss(images, state, text, actions, generator=gen)) * len(idx)
    finally:
        model.train(was)
    return total / len(data)


@torch.no_grad()
def validation_grounding_cm(model: DiffusionModel, data: WindowData, batch_size: int) -> dict[str, float]:
    """Mean table-plane error (cm) of the grounding head at the validation episodes' first ticks, for the named
    object and its place: how well the overhead feature locates what the instruction names."""
    if model.grounding is None or data.grounding is None or len(data) == 0:
        return {}
    was = model.training
    model.eval()
    firsts = data.first_windows()  # the only windows the mask keeps: encode just those
    err_sum = np.zeros(2)
    try:
        for s in range(0, len(firsts), batch_size):
            idx = firsts[s:s + batch_size]
            images, state, text, _ = data.batch(idx)
            target, _ = data.grounding_batch(idx)
            pred = model.predict_grounding(model.encode_observations(images, state, text)).cpu()
            err_sum += torch.linalg.norm((pred - target).reshape(-1, 2, 2), dim=-1).sum(0).numpy()  # object, place
    finally:
        model.train(was)
    cm = 100.0 * GROUNDING_SCALE * err_sum / max(len(firsts), 1)
    return {"val_object_error_cm": float(cm[0]), "val_place_error_cm": float(cm[1])}


# ----------------------------------------------------------------------------- checkpoints
def save_training_checkpoint(folder: Path, model: DiffusionModel, ema: Ema, optimizer, scheduler,
                             state: dict[str, Any]) -> None:
    with atomic_folder(folder) as tmp:
        model.config.save(tmp / CONFIG_NAME)
        save_tensors(ema.model.state_dict(), tmp / WEIGHTS_NAME, metadata={"format": "pt", "model": "DiffusionModel"})
        save_tensors(model.state_dict(), tmp / ONLINE_NAME, metadata={"format": "pt", "model": "DiffusionModel"})
        save_optimizer(optimizer, tmp)
        full = dict(state, scheduler=scheduler.state_dict(), ema_step=ema.step)
        (tmp / TRAINER_STATE_NAME).write_text(json.dumps(full, indent=1))


def _load_into(model: DiffusionModel, path: Path, fresh: Sequence[str] = ()) -> None:
    """Load `path` into `model`, every tensor matching exactly, except those under the `fresh` name prefixes
    (e.g. "text."), which keep their new initialization whatever the file holds."""
    def kept(d):
        return {k: v for k, v in d.items() if not any(k.startswith(p) for p in fresh)}

    tensors = kept(load_tensors(path))
    check_state_dict(kept(model.state_dict()), tensors, str(path))
    model.load_state_dict(tensors, strict=not fresh)


def _match_layouts(optimizer: torch.optim.Optimizer) -> None:
    """Give the reloaded moment buffers their parameter's strides (the encoders are channels_last, the file is
    contiguous): AdamW's kernels then compute exactly what the uninterrupted run did."""
    for group in optimizer.param_groups:
        for p in group["params"]:
            for k, v in optimizer.state.get(p, {}).items():
                if torch.is_tensor(v) and v.shape == p.shape and v.stride() != p.stride():
                    optimizer.state[p][k] = torch.empty_like(p).copy_(v)


@dataclass
class TrainResult:
    model: DiffusionModel  # the EMA model
    history: list[dict[str, Any]] = field(default_factory=list)
    out_dir: Path | None = None

    @property
    def policy(self) -> DiffusionPolicy:
        return DiffusionPolicy(self.model)


def train_policy(config: DiffusionConfig, train_data: WindowData, val_data: WindowData,
                 out_dir: str | Path | None = None, resume: bool = False, device: str | torch.device | None = None,
                 progress: bool = True, max_steps_per_epoch: int | None = None, rollout_every: int = 0,
                 rollout: Callable[[DiffusionPolicy, Sequence[tuple[str, str]]], dict] | None = None,
                 init_from: str | Path | None = None, init_fresh: Sequence[str] = ()) -> TrainResult:
    """Train; with `out_dir`, checkpoint every epoch, log metrics and plot curves there.

    `rollout(policy, sources)`, called every `rollout_every` epochs with the EMA policy and the training data's
    (task, condition) pairs, returns metrics to log (e.g. `rover_drake.rollout.checks.policy_success`, which
    runs closed-loop episodes on validation seeds).

    `resume=True` continues from `out_dir/last` (its config wins, except `epochs`, which may be raised; the LR
    schedule's length is the saved one's).

    `init_from` (a fresh run only) warm-starts from another run's checkpoint folder: its weights, normalization and
    EMA weights (`online.safetensors` and `model.safetensors`, or the latter for both), with a new optimizer, LR
    schedule and EMA step count. The architecture fields of `config` must match the folder's, except in the
    modules named by `init_fresh` (tensor-name prefixes such as "text."), which start from their new
    initialization: e.g. a new instruction encoder over trained image encoders and U-Net.
    """
    from tqdm.auto import tqdm

    out = Path(out_dir) if out_dir is not None else None
    if len(train_data) == 0:
        raise ValueError("no training windows")
    start_epoch, step, history = 0, 0, []
    if resume and init_from is not None:
        raise ValueError("resume continues a run and init_from starts one: give one of them")
    if config.grounding_weight > 0 and train_data.grounding is None:
        raise ValueError("grounding_weight > 0 needs grounding targets in the training data (load_demonstrations "
                         "reads them from each episode's scene)")
    if config.grounding_counterfactual and train_data.counterfactual is None:
        raise ValueError("grounding_counterfactual=true needs episodes with a counterfactual instruction "
                         "(load_demonstrations makes them for pick_place scenes, window_data_from_arrays takes "
                         "'counterfactual' per episode); these have none")
    if resume:
        if out is None or not (out / LAST / TRAINER_STATE_NAME).is_file():
            raise FileNotFoundError(f"nothing to resume: {out}/{LAST}/{TRAINER_STATE_NAME} does not exist")
        saved = DiffusionConfig.load(out / LAST / CONFIG_NAME)
        saved.epochs = max(saved.epochs, config.epochs)
        config = saved
        try:
            state = json.loads((out / LAST / TRAINER_STATE_NAME).read_text())
            start_epoch, step, total = int(state["epoch"]), int(state["step"]), int(state["total_steps"])
            sched_state, ema_step = state["scheduler"], int(state["ema_step"])
        except (json.JSONDecodeError, KeyError, ValueError, TypeError) as exc:
            raise CheckpointError(f"{out / LAST / TRAINER_STATE_NAME} is corrupt: {exc}") from exc
        model = DiffusionModel(config, device=device)
        _load_into(model, out / LAST / ONLINE_NAME)
        ema = Ema(model, config.ema_power, config.ema_max_decay, step=ema_step)
        _load_into(ema.model, out / LAST / WEIGHTS_NAME)
        optimizer = make_optimizer(model, config)
        # The scheduler's constructor writes lr into the groups, so the saved optimizer state is loaded after it.
        scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lr_lambda(config, total))
        load_optimizer(optimizer, out / LAST)
        _match_layouts(optimizer)
        scheduler.load_state_dict(sched_state)
        history = read_jsonl(out / LOG_NAME)[:start_epoch]
    else:
        torch.manual_seed(config.seed)
        model = DiffusionModel(config, device=device)
        model.set_normalization(train_data.action, train_data.state)
        ema = Ema(model, config.ema_power, config.ema_max_decay)
        if init_from is not None:
            src = Path(init_from)
            if not (src / WEIGHTS_NAME).is_file():
                raise FileNotFoundError(f"--init {src}: expected a checkpoint folder with {WEIGHTS_NAME}")
            fresh = tuple(init_fresh)
            _load_into(model, src / ONLINE_NAME if (src / ONLINE_NAME).is_file() else src / WEIGHTS_NAME, fresh)
            _load_into(ema.model, src / WEIGHTS_NAME, fresh)  # its fresh modules are the online model's copy
        optimizer = make_optimizer(model, config)
        bs0 = min(config.batch_size, len(train_data))
        spe = len(train_data) // bs0 if max_steps_per_epoch is None else min(len(train_data) // bs0,
                                                                            max_steps_per_epoch)
        total = spe * config.epochs
        scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lr_lambda(config, total))
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            (out / LOG_NAME).write_text("")
    n = len(train_data)
    bs = min(config.batch_size, n)
    steps_per_epoch = n // bs if max_steps_per_epoch is None else min(n // bs, max_steps_per_epoch)
    for epoch in range(start_epoch, config.epochs):
        # Per-epoch seeds: a resumed run draws exactly what the uninterrupted one would have.
        gen = torch.Generator(device=model.device).manual_seed(config.seed * 100003 + epoch)
        order = epoch_order(config, epoch, n, bs, steps_per_epoch, train_data.first_windows())
        model.train()
        t0 = time.time()
        loss_sum, aux_sum, cf_sum = 0.0, 0.0, 0.0
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}/{config.epochs}", disable=not progress,
                   leave=False)
        for i in bar:
            idx = order[i * bs:(i + 1) * bs]
            images, state, text, actions = train_data.batch(idx)
            parts: dict[str, float] = {}
            loss = model.compute_loss(images, state, text, actions, generator=gen, parts=parts,
                                      grounding=train_data.grounding_batch(idx))
            cf = train_data.counterfactual_batch(idx) if config.grounding_counterfactual else None
            if cf is not None:  # the same first frames, the other object named, its xy the target
                keep, cf_text, cf_target = cf
                cf_loss = model.grounding_loss({cam: v[keep] for cam, v in images.items()}, state[keep], cf_text,
                                               cf_target, generator=gen)
                loss = loss + config.grounding_weight * cf_loss
                cf_sum += float(cf_loss.detach())
            if not torch.isfinite(loss):
                raise FloatingPointError(f"training loss became {float(loss)} at step {step}; lower the lr")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
            optimizer.step()
            scheduler.step()
            ema.update(model)
            loss_sum += parts["diffusion"]  # the diffusion term alone, comparable across runs and with val_loss
            aux_sum += parts.get("grounding", 0.0)
            step += 1
            bar.set_postfix(loss=f"{float(loss.detach()):.4f}")
        bar.close()
        train_s = time.time() - t0
        row: dict[str, Any] = {"epoch": epoch + 1, "step": step, "lr": optimizer.param_groups[0]["lr"],
                               "train_loss": loss_sum / max(steps_per_epoch, 1),
                               "val_loss": validation_loss(ema.model, val_data, bs),
                               "epoch_s": train_s, "step_s": train_s / max(steps_per_epoch, 1)}
        if model.grounding is not None:
            row["train_grounding_loss"] = aux_sum / max(steps_per_epoch, 1)
            if config.grounding_counterfactual:
                row["train_counterfactual_grounding_loss"] = cf_sum / max(steps_per_epoch, 1)
            row.update(validation_grounding_cm(ema.model, val_data, bs))
        if rollout is not None and rollout_every and (epoch + 1) % rollout_every == 0:
            row.update(rollout(DiffusionPolicy(ema.model), train_data.sources))
        history.append(row)
        log_epoch(row, out / LOG_NAME if out is not None else None, progress)
        if out is not None:
            save_training_checkpoint(out / LAST, model, ema, optimizer, scheduler,
                                     {"epoch": epoch + 1, "step": step, "total_steps": total})
            plot_curves(history, out / PLOT_NAME)
    if out is not None:
        ema.model.save_pretrained(out / FINAL)
    return TrainResult(ema.model.eval(), history, out)


def plot_curves(history: list[dict[str, Any]], path: Path) -> None:
    """Train/val loss (log scale), learning rate and rollout success against epoch (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [r["epoch"] for r in history]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for key in ("train_loss", "val_loss"):
        axes[0].plot(ep, [r.get(key, float("nan")) for r in history], marker="o", ms=3, label=key)
    axes[0].set_yscale("log")
    axes[0].set_title("diffusion loss")
    axes[1].plot(ep, [r["lr"] for r in history], marker="o", ms=3)
    axes[1].set_title("learning rate")
    roll = [(r["epoch"], r["rollout_success"]) for r in history if "rollout_success" in r]
    if roll:
        axes[2].plot(*zip(*roll), marker="o", ms=4)
    axes[2].set_ylim(-0.05, 1.05)
    axes[2].set_title("rollout success (val seeds)")
    for ax in axes:
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)
