"""Training the locator verifier (`rover-drake train-locator`), in two stages.

    rover-drake collect --task pick_place --episodes 330 --seed 6000 --policy-checkpoint DP --out D/pp
                                              (DP: models/checkpoints/dp; stack_bowls and push_button likewise)
    rover-drake train-locator --data D/pp D/sb D/pb --out runs/locator          (--resume after an interruption)

1. The locator, on every row of `locator_data.py` (own and swapped words): a cross-entropy of each keypoint's
   attention against a Gaussian at the labelled point's pixel, plus a smooth-L1 of its table point in cm.
2. The head, on the labelled ticks alone (no images): the expert's 6-D action from the state and the *true*
   points jittered by `point_jitter` (1 cm), so that it learns the expert's law, not the locator's errors.

Both stages: AdamW, a one-cycle learning rate, one checkpoint per epoch in `OUT/last/` (the verifier, its
optimizer, trainer_state.json), written atomically, so that `--resume` continues after the last finished epoch and
draws what an uninterrupted run would have. `OUT/final/` is the finished verifier (a `LocatorVerifier` folder,
what `--verifier` takes); `OUT/metrics.jsonl` has one line per epoch; `OUT/val_by_task.json` the held-out episodes'
metrics per task. Episodes are split whole.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from rover_drake.checkpoints import (TRAINER_STATE_NAME, CheckpointError, JsonConfig, load_optimizer, log_epoch,
                                     save_training_checkpoint)

from .configuration_locator import COLOUR_GROUNDINGS, LocatorConfig
from .colour_aug import hue_rotations, recolour_words, rotate_images
from .locator_data import LocatorRows, load_row_sets
from .modeling_locator import LocatorVerifier

LAST, FINAL, LOG_NAME, VAL_BY_TASK_NAME, TRAIN_CONFIG_NAME = (
    "last", "final", "metrics.jsonl", "val_by_task.json", "train_config.json")
STAGES = ("locator", "head")
CM = 100.0  # the keypoint loss in centimetres


@dataclass
class LocatorTrainConfig(JsonConfig):
    """How `train_locator` trains (saved as OUT/train_config.json; a resumed run reads it back)."""

    CONFIG_LABEL = "locator training config"

    epochs_locator: int = 3
    epochs_head: int = 80
    lr_locator: float = 2e-3
    lr_head: float = 1e-3
    batch_locator: int = 64
    batch_head: int = 128
    weight_decay: float = 1e-4
    warmup: float = 0.05  # the share of each stage's steps spent warming up
    point_jitter: float = 0.01  # metres of noise on the head's true points
    stride: int = 2  # every stride-th tick trains the locator (the head takes every tick)
    swap_stride: int = 6  # every swap_stride-th tick also gives a swapped-words row (0: none)
    val_fraction: float = 0.1
    seed: int = 0
    # the share of locator rows whose hue (image and colour words) is rotated by a random angle (colour_aug.py);
    # needs a model with colour grounding
    hue_rotation: float = 0.0

    def __post_init__(self) -> None:
        for k in ("epochs_locator", "epochs_head", "batch_locator", "batch_head", "stride"):
            if not isinstance(getattr(self, k), int) or getattr(self, k) < 1:
                raise ValueError(f"{k} must be a positive integer, got {getattr(self, k)!r}")
        for k in ("lr_locator", "lr_head"):
            if not (isinstance(getattr(self, k), (int, float)) and getattr(self, k) > 0):
                raise ValueError(f"{k} must be a positive number, got {getattr(self, k)!r}")
        if not 0 <= self.warmup < 1:
            raise ValueError(f"warmup must be a fraction in [0, 1), got {self.warmup!r}")
        if not (isinstance(self.hue_rotation, (int, float)) and 0 <= self.hue_rotation <= 1):
            raise ValueError(f"hue_rotation must be a fraction in [0, 1], got {self.hue_rotation!r}")


def one_cycle_lr(step: int, total: int, peak: float, warmup: float) -> float:
    """The learning rate at `step` of `total`: a cosine rise from peak/25 to peak over the first `warmup` share,
    then a cosine fall to peak/25e4 (the shape of torch's OneCycleLR, as a pure function of the step, so that a
    resumed run needs no scheduler state)."""
    start, end = peak / 25.0, peak / 25e4
    rise = max(1, int(round(warmup * total)))
    if step < rise:
        return start + (peak - start) * (1 - math.cos(math.pi * step / rise)) / 2
    t = min(1.0, (step - rise) / max(1, total - rise))
    return end + (peak - end) * (1 + math.cos(math.pi * t)) / 2


def _images(batch: np.ndarray, device: torch.device) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(batch)).to(device).permute(0, 3, 1, 2).float() / 255.0


def locator_loss(model: LocatorVerifier, image: torch.Tensor, words: torch.Tensor,
                 points: torch.Tensor) -> torch.Tensor:
    """The mean over rows and both points of the heatmap cross-entropy plus the smooth-L1 of the table point (cm)."""
    pts, logatt = model.loc(image, words)
    err = F.smooth_l1_loss(pts * CM, points * CM, reduction="none").sum(-1) + model.loc.heatmap_loss(logatt, points)
    return err.mean()


@torch.no_grad()
def locate(model: LocatorVerifier, rows: LocatorRows, batch: int = 256) -> np.ndarray:
    """[R, 2, 2] the located points of every row."""
    device = model.loc.grid.device
    out = [model.loc(_images(rows.image[i:i + batch], device),
                     torch.from_numpy(rows.words[i:i + batch]).to(device))[0].cpu().numpy()
           for i in range(0, len(rows), batch)]
    return np.concatenate(out).astype(np.float64)


@torch.no_grad()
def held_out_metrics(model: LocatorVerifier, rows: LocatorRows, located: np.ndarray | None = None) -> dict[str, dict]:
    """Per task and "all": the median keypoint errors in cm (own words; swapped words), and, on labelled rows, the
    mean x, y error of the head's estimate against the expert's label with the located points and with the true
    ones, beside predicting zero, and the median cosine of the x, y estimate where the label moves (|.| > 0.2)."""
    model.eval()
    if located is None:
        located = locate(model, rows)
    device = model.loc.grid.device
    err_cm = np.linalg.norm(located - rows.points, axis=-1) * CM
    lab = rows.labelled
    est, est_true = np.full((len(rows), 6), np.nan), np.full((len(rows), 6), np.nan)
    if lab.any():
        s, t = torch.from_numpy(rows.state[lab]).to(device), torch.from_numpy(rows.task[lab]).to(device)
        est[lab] = model.head(s, torch.from_numpy(located[lab]).float().to(device), t).cpu().numpy()
        est_true[lab] = model.head(s, torch.from_numpy(rows.points[lab]).to(device), t).cpu().numpy()
    out = {}
    groups = {name: rows.task == i for i, name in enumerate(model.config.tasks)}
    groups["all"] = np.ones(len(rows), bool)
    for name, g in groups.items():
        if not g.any():
            continue
        own, swapped = g & lab, g & ~lab
        a = rows.action[own, :2]

        def xy_err(e):
            return float(np.linalg.norm(e[own, :2] - a, axis=1).mean()) if own.any() else float("nan")

        moving = np.linalg.norm(a, axis=1) > 0.2
        e = est[own, :2][moving]
        cos = (e * a[moving]).sum(1) / np.maximum(np.linalg.norm(e, axis=1) * np.linalg.norm(a[moving], axis=1), 1e-9)
        out[name] = {
            "rows": int(g.sum()),
            "object_cm": float(np.median(err_cm[own, 0])) if own.any() else float("nan"),
            "place_cm": float(np.median(err_cm[own, 1])) if own.any() else float("nan"),
            "swapped_object_cm": float(np.median(err_cm[swapped, 0])) if swapped.any() else float("nan"),
            "xy_err": xy_err(est), "xy_err_true_points": xy_err(est_true),
            "xy_err_zero": float(np.linalg.norm(a, axis=1).mean()) if own.any() else float("nan"),
            "cos_xy": float(np.median(cos)) if len(cos) else float("nan"),
        }
    return out


def _optimizer(params, lr: float, weight_decay: float) -> torch.optim.AdamW:
    return torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay)


def train_locator(folders: list[str | Path], out_dir: str | Path, train_config: LocatorTrainConfig | None = None,
                  model_config: LocatorConfig | None = None, resume: bool = False, progress: bool = True,
                  device: str | torch.device | None = None) -> LocatorVerifier:
    """Train a locator verifier on the episode folders (see the module docstring); returns the finished model,
    also saved in `out_dir/final`."""
    from tqdm.auto import tqdm

    out = Path(out_dir)
    device = torch.device(device if device is not None else ("cuda" if torch.cuda.is_available() else "cpu"))
    if resume:
        if not (out / LAST / TRAINER_STATE_NAME).is_file():
            raise FileNotFoundError(f"nothing to resume: {out / LAST / TRAINER_STATE_NAME} does not exist")
        tc = LocatorTrainConfig.load(out / TRAIN_CONFIG_NAME)
        model = LocatorVerifier.from_pretrained(out / LAST, device=device)
        try:
            state = json.loads((out / LAST / TRAINER_STATE_NAME).read_text())
            stage, epoch, step = state["stage"], int(state["epoch"]), int(state["step"])
        except (json.JSONDecodeError, KeyError, ValueError) as exc:
            raise CheckpointError(f"{out / LAST / TRAINER_STATE_NAME} is corrupt: {exc}") from exc
    else:
        if (out / LAST).exists():
            raise FileExistsError(f"{out} already holds a run ({out / LAST}); pass resume=True (--resume) to go on "
                                  "with it, or choose a new folder")
        tc = train_config or LocatorTrainConfig()
        torch.manual_seed(tc.seed)
        model = LocatorVerifier(model_config or LocatorConfig.from_scenario()).to(device)
        if tc.hue_rotation > 0 and model.config.colour_grounding == "off":
            raise ValueError("hue_rotation needs a locator with colour grounding (LocatorConfig.colour_grounding "
                             f"'add' or 'replace', --colour-grounding); this one has 'off'")
        out.mkdir(parents=True, exist_ok=True)
        tc.save(out / TRAIN_CONFIG_NAME)
        (out / LOG_NAME).write_text("")
        stage, epoch, step = STAGES[0], 0, 0
    cfg = model.config

    def run_stage(name: str, rows: LocatorRows, epochs: int, batch: int, lr: float, loss_fn, start: int,
                  step0: int, optimizer) -> None:
        n = len(rows)
        bs = min(batch, n)
        per_epoch = n // bs
        total = per_epoch * epochs
        s = step0
        for ep in range(start, epochs):
            gen = torch.Generator(device=device).manual_seed(tc.seed * 100003 + 1000 * STAGES.index(name) + ep)
            order = np.random.default_rng([tc.seed, STAGES.index(name), ep]).permutation(n)
            model.train()
            t0, total_loss = time.time(), 0.0
            bar = tqdm(range(per_epoch), desc=f"{name} {ep + 1}/{epochs}", disable=not progress, leave=False)
            for i in bar:
                for g in optimizer.param_groups:
                    g["lr"] = one_cycle_lr(s, total, lr, tc.warmup)
                b = np.sort(order[i * bs:(i + 1) * bs])
                loss = loss_fn(rows, b, gen)
                if not torch.isfinite(loss):
                    raise FloatingPointError(f"the {name} loss became {loss.item()} at step {s}; lower the lr")
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                total_loss += loss.item()
                s += 1
                bar.set_postfix(loss=f"{loss.item():.3f}")
            bar.close()
            row = {"stage": name, "epoch": ep + 1, "step": s, "train_loss": total_loss / max(per_epoch, 1),
                   "epoch_s": round(time.time() - t0, 1)}
            if name == "locator" or ep + 1 == epochs or (ep + 1) % 10 == 0:
                # stage 2 trains the head alone: the held-out rows' located points are those stage 1 left
                m = held_out_metrics(model, val_loc, None if name == "locator" else located)["all"]
                keys = ("object_cm", "place_cm", "swapped_object_cm") if name == "locator" else \
                    ("xy_err", "xy_err_true_points", "xy_err_zero", "cos_xy")  # the head is untrained in stage 1
                row.update({f"val_{k}": m[k] for k in keys})
            # The checkpoint first: a run killed between the two logs the epoch again on resume, never loses it.
            save_training_checkpoint(out / LAST, model, optimizer, {"stage": name, "epoch": ep + 1, "step": s})
            log_epoch(row, out / LOG_NAME, progress)

    # One read of the episodes: the locator's rows (with images) and the head's (every labelled tick, none).
    rows_loc, rows_head = load_row_sets(folders, cfg, [(tc.stride, tc.swap_stride, True), (1, 0, False)])
    train_loc, val_loc = rows_loc.split(tc.val_fraction, tc.seed)
    train_head, _ = rows_head.split(tc.val_fraction, tc.seed)  # the same episodes held out as for the locator
    if progress:
        print(f"train-locator: {len(train_loc)} locator rows ({int(train_loc.labelled.sum())} with labels), "
              f"{len(val_loc)} held out")

    def rotate_hues(image, words, gen):  # a random share of the rows, each by its own angle
        n = image.shape[0]
        theta = 2 * math.pi * torch.rand(n, generator=gen, device=device)
        theta = torch.where(torch.rand(n, generator=gen, device=device) < tc.hue_rotation, theta, 0.0)
        rot = hue_rotations(theta)
        return rotate_images(image, rot), recolour_words(words, rot, model.loc.colour_rgb, cfg.word_buckets)

    def loc_loss(rows, b, gen):
        image, words = _images(rows.image[b], device), torch.from_numpy(rows.words[b]).to(device)
        if tc.hue_rotation > 0:
            image, words = rotate_hues(image, words, gen)
        return locator_loss(model, image, words, torch.from_numpy(rows.points[b]).to(device))

    if stage == "locator":
        if epoch < tc.epochs_locator:
            opt = _optimizer(model.loc.parameters(), tc.lr_locator, tc.weight_decay)
            if epoch > 0:
                load_optimizer(opt, out / LAST)
            run_stage("locator", train_loc, tc.epochs_locator, tc.batch_locator, tc.lr_locator, loc_loss, epoch,
                      step, opt)
        epoch, step = 0, 0
    # Stage 2: the head, on every labelled tick, without images.
    model.eval()
    located = locate(model, val_loc)

    def head_loss(rows, b, gen):
        pts = torch.from_numpy(rows.points[b]).to(device)
        jit = pts + tc.point_jitter * torch.randn(pts.shape, generator=gen, device=device)
        pred = model.head(torch.from_numpy(rows.state[b]).to(device), jit, torch.from_numpy(rows.task[b]).to(device))
        return F.mse_loss(pred, torch.from_numpy(rows.action[b]).to(device))

    if epoch < tc.epochs_head:
        opt = _optimizer(model.head.parameters(), tc.lr_head, tc.weight_decay)
        if epoch > 0:
            load_optimizer(opt, out / LAST)
        run_stage("head", train_head, tc.epochs_head, tc.batch_head, tc.lr_head, head_loss, epoch, step, opt)
    model.eval()
    (out / VAL_BY_TASK_NAME).write_text(json.dumps(held_out_metrics(model, val_loc, located), indent=1) + "\n")
    model.save_pretrained(out / FINAL)
    return model


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, nargs="+", required=True,
                        help="episode folders that record object poses (`rover-drake collect`; on-policy ones, "
                             "--policy-checkpoint, are what the shipped verifier trained on)")
    parser.add_argument("--out", type=Path, required=True, help="run folder (last/, final/, metrics.jsonl)")
    parser.add_argument("--epochs-locator", type=int, default=None, help="locator epochs (default 3)")
    parser.add_argument("--epochs-head", type=int, default=None, help="head epochs (default 80)")
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--colour-grounding", choices=COLOUR_GROUNDINGS, default=None,
                        help="embed colour words from their RGB (matplotlib's CSS4 table) as well as their hash "
                             "(add) or instead of it (replace); default off")
    parser.add_argument("--hue-rotation", type=float, default=None, metavar="P",
                        help="rotate the hue of a share P of the locator's rows, image and colour words together "
                             "(colour_aug.py; needs --colour-grounding add or replace); default 0")
    parser.add_argument("--resume", action="store_true", help="continue OUT's run after its last finished epoch")
    parser.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(max(1, args.threads))
    overrides: dict[str, Any] = {k: v for k, v in (("epochs_locator", args.epochs_locator),
                                                   ("epochs_head", args.epochs_head), ("seed", args.seed),
                                                   ("hue_rotation", args.hue_rotation))
                                 if v is not None}
    if args.colour_grounding is not None:
        overrides["colour_grounding"] = args.colour_grounding
    if args.resume and overrides:
        raise ValueError("--resume continues the run as it was configured (OUT/train_config.json, OUT/last); "
                         f"drop {', '.join('--' + k.replace('_', '-') for k in overrides)}")
    model_config = overrides.pop("colour_grounding", None)
    model_config = None if model_config is None else LocatorConfig.from_scenario(colour_grounding=model_config)
    train_locator(args.data, args.out, LocatorTrainConfig(**overrides), model_config=model_config,
                  resume=args.resume, progress=not args.quiet, device=args.device)
    per_task = json.loads((args.out / VAL_BY_TASK_NAME).read_text())
    for name, m in per_task.items():
        print(f"  {name:>12}: " + ", ".join(f"{k}={m[k]:.3f}" for k in
                                              ("object_cm", "place_cm", "swapped_object_cm", "xy_err",
                                               "xy_err_true_points", "xy_err_zero")))
    print(f"train-locator: done; the verifier is in {args.out / FINAL} (rover-drake eval --prm {args.out / FINAL})")
    return 0
