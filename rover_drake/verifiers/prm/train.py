"""Training the RoVer PRM with anchor-centered tuples (`rover-drake train-prm`).

    rover-drake train-prm --data demos/pick_place --subsample 0.2 --out runs/prm
    rover-drake train-prm --data demos/pick_place_seen demos/push_button_seen demos/stack_bowls_seen --out runs/prm
    rover-drake train-prm --synthetic --preset tiny --epochs 5 --out runs/prm_synth
    rover-drake train-prm ... --resume        # continue an interrupted run from its last epoch checkpoint

The run folder holds `last/` (config.json, model.safetensors, optimizer state, trainer_state.json: written after
every epoch, atomically), `final/` (the finished model), `metrics.jsonl` (one line per epoch), `curves.png` and
`val_by_task.json` (the finished model's validation metrics per task).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rover_drake.checkpoints import (TRAINER_STATE_NAME, CheckpointError, load_optimizer, log_epoch, parse_override,
                                     read_jsonl, save_training_checkpoint)
from rover_drake.interfaces import POSE_DIM

from .configuration_prm import PrmConfig
from .dataset import PrmSteps, load_demonstrations, synthetic_steps
from .losses import expert_loss, preference_mask, total_loss
from .metrics import angle_error_deg, cosine_alignment, monotonicity, pairwise_accuracy
from .modeling_prm import RoVerPrm
from .policy_tuples import mix_cone_tuples, mix_policy_tuples
from .sampling import anchor_scales, direction_targets, rmse_to_expert, sample_anchor_tuples, sample_distance_sweep

LAST, FINAL, LOG_NAME, PLOT_NAME = "last", "final", "metrics.jsonl", "curves.png"
VAL_BY_TASK_NAME = "val_by_task.json"  # the finished model's validation metrics per task and overall


@dataclass
class TrainResult:
    model: RoVerPrm
    history: list[dict[str, Any]] = field(default_factory=list)
    out_dir: Path | None = None


def lr_at(step: int, total: int, config: PrmConfig) -> float:
    """Linear warmup, then cosine decay to 10% of the peak."""
    if step < config.warmup_steps:
        return config.lr * (step + 1) / config.warmup_steps
    progress = min(1.0, (step - config.warmup_steps) / max(1, total - config.warmup_steps))
    return config.lr * (0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * progress)))


def _tuples(config: PrmConfig, expert: torch.Tensor, gen: torch.Generator):
    """Anchor tuples for a batch, and which of them were drawn at sigma_far ([B] bool)."""
    scales = anchor_scales(expert.shape[0], config.sigma_base, config.sigma_far, config.far_fraction, gen,
                           expert.device, expert.dtype)
    tuples = sample_anchor_tuples(expert, scales, config.k_adapt, config.sigma_min, config.num_better,
                                  config.num_worse, generator=gen)
    return tuples, scales > config.sigma_base


def _cone(config: PrmConfig) -> tuple[float, float, float]:
    """(alpha, sigma, axis_angle) of the cone tuples, angles in radians."""
    return math.radians(config.cone_alpha_deg), config.policy_expansion_sigma, math.radians(config.cone_axis_deg)


def train_step(model: RoVerPrm, optimizer: torch.optim.Optimizer, obs: dict, expert: torch.Tensor,
               config: PrmConfig, gen: torch.Generator, proposals: torch.Tensor | None = None) -> dict[str, float]:
    """One optimisation step on a batch of observations: sample tuples (anchors, and policy-proposal tuples where
    `proposals` [B, P, 7] has rows), full forward, loss (plus the auxiliary expert regression where
    `lambda_expert` > 0), clip, AdamW."""
    tuples, far = _tuples(config, expert, gen)
    actions = mix_policy_tuples(tuples.actions, proposals, config.policy_tuple_fraction, config.policy_expansion_sigma, gen)
    actions = mix_cone_tuples(actions, proposals, expert, config.cone_tuple_fraction, *_cone(config), gen)
    aux = config.lambda_expert > 0
    out = model(obs, actions, share_prefix=config.train_share_prefix, return_expert=aux,
                proposals=proposals if config.proposal_context else None)
    rewards, directions = out[0], out[1]
    dist = rmse_to_expert(expert, actions)
    losses = total_loss(rewards, directions, dist, direction_targets(expert, actions),
                        config.lambda_dir, config.lambda_rew,
                        reward_rows=~far if config.far_losses == "direction" else None)
    if aux:
        losses["loss_expert"] = expert_loss(out[2], expert[:, :POSE_DIM])
        losses["loss"] = losses["loss"] + config.lambda_expert * losses["loss_expert"]
    optimizer.zero_grad(set_to_none=True)
    losses["loss"].backward()
    grad_norm = torch.nn.utils.clip_grad_norm_([p for p in model.parameters() if p.requires_grad], config.grad_clip)
    optimizer.step()
    out = {k: float(v.detach()) for k, v in losses.items()}
    out["grad_norm"] = float(grad_norm)
    return out


@torch.no_grad()
def evaluate(model: RoVerPrm, data: PrmSteps, config: PrmConfig, seed: int = 12345, batch_size: int = 64,
             sweep: int = 16) -> dict[str, float]:
    """Validation on fixed anchor tuples: pairwise accuracy, cosine alignment, angle error (deg), and the
    Spearman monotonicity of the score against distance to the expert (over a `sweep` of radii per tick).
    Where ticks carry policy proposals, also on policy-proposal tuples: `val_policy_pairwise_acc` and
    `val_policy_top1` (how often the top reward is the candidate nearest the expert), and on cone tuples:
    `val_policy_cone_pairwise_acc`. With an expert head,
    `val_expert_error`: the mean 6-D distance of its estimate to the expert's pose."""
    was_training = model.training
    model.eval()
    gen = torch.Generator(device=model.device).manual_seed(seed)
    pgen = torch.Generator(device=model.device).manual_seed(seed + 1)  # the anchor draws stay as they were
    acc_n = acc_sum = 0.0
    pol = {"pairs": 0.0, "correct": 0.0, "ticks": 0, "top1": 0}
    cone = {"pairs": 0.0, "correct": 0.0}
    cgen = torch.Generator(device=model.device).manual_seed(seed + 2)
    cos_parts, ang_parts, mono_parts, weights = [], [], [], []
    aux = model.expert_head is not None
    expert_err = []
    has_proposals = data.has_proposals  # [N], once: a full pass over the proposals
    context = config.proposal_context
    try:
        for start in range(0, len(data), batch_size):
            idx = np.arange(start, min(start + batch_size, len(data)))
            obs, expert = data.batch(idx)
            expert = torch.from_numpy(expert).to(model.device)
            tup, _ = _tuples(config, expert, gen)
            sweep_actions = sample_distance_sweep(expert, sweep, max_radius=5 * config.sigma_base, generator=gen)
            actions = torch.cat([tup.actions, sweep_actions], dim=1)
            props = None if data.proposals is None else torch.from_numpy(data.proposals[idx]).to(model.device)
            res = model(obs, actions, share_prefix=True, return_expert=aux, proposals=props if context else None)
            rewards, directions = res[0], res[1]
            if aux:
                expert_err.append((res[2] - expert[:, :POSE_DIM]).norm(dim=-1).cpu())
            k = tup.actions.shape[1]
            dist = rmse_to_expert(expert, actions)
            u_gt = direction_targets(expert, actions)
            pairs = len(idx) * k * (k - 1) / 2
            acc_sum += pairwise_accuracy(rewards[:, :k], dist[:, :k]) * pairs
            acc_n += pairs
            cos_parts.append(cosine_alignment(directions[:, :k], u_gt[:, :k]))
            ang_parts.append(angle_error_deg(directions[:, :k], u_gt[:, :k]))
            mono_parts.append(monotonicity(rewards[:, k:], dist[:, k:]))
            weights.append(len(idx))
            has = torch.from_numpy(has_proposals[idx]).to(model.device)
            if bool(has.any()):
                p_actions = mix_policy_tuples(tup.actions, props, 1.0, config.policy_expansion_sigma, pgen)
                p_rewards, _ = model(obs, p_actions, share_prefix=True, proposals=props if context else None)
                p_rewards, p_dist = p_rewards[has], rmse_to_expert(expert, p_actions)[has]
                pairs = int(preference_mask(p_dist).sum())
                pol["pairs"] += pairs
                pol["correct"] += pairwise_accuracy(p_rewards, p_dist) * pairs
                pol["ticks"] += int(has.sum())
                pol["top1"] += int((p_dist.gather(1, p_rewards.argmax(1, keepdim=True)).squeeze(1)
                                    <= p_dist.min(1).values).sum())
                if config.policy_expansion_sigma > 0:  # the cone's step scale; 0 leaves no cone to rank
                    c_actions = mix_cone_tuples(tup.actions, props, expert, 1.0, *_cone(config), cgen)
                    c_rewards, _ = model(obs, c_actions, share_prefix=True, proposals=props if context else None)
                    c_rewards, c_dist = c_rewards[has], rmse_to_expert(expert, c_actions)[has]
                    pairs = int(preference_mask(c_dist).sum())
                    cone["pairs"] += pairs
                    cone["correct"] += pairwise_accuracy(c_rewards, c_dist) * pairs
    finally:
        model.train(was_training)
    w = np.asarray(weights, dtype=float)
    out = {
        "val_pairwise_acc": acc_sum / max(acc_n, 1.0),
        "val_cosine": float(np.average(cos_parts, weights=w)),
        "val_angle_deg": float(np.average(ang_parts, weights=w)),
        "val_spearman": float(np.average(mono_parts, weights=w)),
    }
    if aux:
        out["val_expert_error"] = float(torch.cat(expert_err).mean())
    if pol["ticks"]:
        out["val_policy_pairwise_acc"] = pol["correct"] / max(pol["pairs"], 1.0)
        out["val_policy_top1"] = pol["top1"] / pol["ticks"]
        if cone["pairs"]:
            out["val_policy_cone_pairwise_acc"] = cone["correct"] / cone["pairs"]
        out["val_policy_ticks"] = pol["ticks"]
    return out


def evaluate_by_task(model: RoVerPrm, data: PrmSteps, config: PrmConfig, seed: int = 12345) -> dict[str, dict]:
    """`evaluate` on each task's validation ticks, and "all": their tick-weighted mean, which is each metric over
    all ticks on the same draws (every metric is a per-tick mean with the same pairs per tick). The policy-tuple
    metrics are weighted by the ticks that carry proposals, over the tasks that have them."""
    out = {name: dict(evaluate(model, part, config, seed=seed), ticks=len(part))
           for name, part in data.by_task().items() if len(part)}
    weight = {k: "val_policy_ticks" if k.startswith("val_policy_") else "ticks" for m in out.values() for k in m}
    agg: dict[str, float] = {}
    for k, w in weight.items():
        rows = [m for m in out.values() if k in m]
        total = sum(m[w] for m in rows)
        agg[k] = total if k in ("ticks", "val_policy_ticks") else sum(m[k] * m[w] for m in rows) / max(total, 1)
    out["all"] = agg
    return out


def frozen_perception(model: RoVerPrm) -> str | None:
    """The attribute name of the model's frozen perception module ("dp_perception", "locator_perception"), or
    None for the PRM's own ViT."""
    for name in ("dp_perception", "locator_perception"):
        if getattr(model, name) is not None:
            return name
    return None


def load_perception(model: RoVerPrm, folder: str | Path) -> None:
    """Copy a checkpoint folder's weights into the model's frozen perception: a Diffusion Policy's encoders or a
    locator's network, as the model's perception is."""
    if model.dp_perception is not None:
        model.dp_perception.load_policy_weights(folder)
    elif model.locator_perception is not None:
        model.locator_perception.load_locator_weights(folder)
    else:
        raise ValueError("this PRM sees through its own ViT; it has no frozen perception to load")


def make_optimizer(model: RoVerPrm, config: PrmConfig) -> torch.optim.AdamW:
    # No weight decay on biases, norms, embeddings and the query tokens (GPT-2 practice).
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        (decay if p.ndim >= 2 and "wpe" not in name and "embedding" not in name else no_decay).append(p)
    return torch.optim.AdamW([{"params": decay, "weight_decay": config.weight_decay},
                              {"params": no_decay, "weight_decay": 0.0}], lr=config.lr, betas=(0.9, 0.95),
                             fused=model.device.type in ("cpu", "cuda"))


def train_prm(config: PrmConfig, train_data: PrmSteps, val_data: PrmSteps, out_dir: str | Path | None = None,
              resume: bool = False, device: str | torch.device | None = None, progress: bool = True,
              max_steps_per_epoch: int | None = None, init_from: str | Path | None = None,
              perception_from: str | Path | None = None) -> TrainResult:
    """Train a PRM; with `out_dir`, checkpoint every epoch, log metrics and plot curves there.

    `resume=True` continues from `out_dir/last` (its config wins, except `epochs`, which may be raised).
    `init_from`: a fresh run starts from that PRM checkpoint's weights (fine-tuning; `config` must build the same
    network, e.g. `PrmConfig.load` of its config.json with other training settings) and a new optimizer.
    `perception_from` (with `init_from`, for a PRM that sees through a Diffusion Policy or a locator): that
    checkpoint's frozen network replaces the one inside the `init_from` checkpoint; everything else starts from its
    weights.
    """
    from tqdm.auto import tqdm

    out = Path(out_dir) if out_dir is not None else None
    if len(train_data) == 0 or len(val_data) == 0:
        raise ValueError(f"need training and validation ticks, got {len(train_data)} and {len(val_data)}")
    if train_data.image_size != config.image_size:
        raise ValueError(f"data images are {train_data.image_size}px but config.image_size={config.image_size}")
    if config.proposal_context:  # the prefix needs each tick's proposals: train and validate where they exist
        train_data, val_data = (d.subset(np.flatnonzero(d.has_proposals)) for d in (train_data, val_data))
        if len(train_data) == 0 or len(val_data) == 0:
            raise ValueError("PrmConfig.proposal_context needs ticks with recorded proposals (--proposals) in both "
                             f"the training and the validation episodes; found {len(train_data)} and {len(val_data)}")
    start_epoch, step, history = 0, 0, []
    if resume:
        if out is None or not (out / LAST / TRAINER_STATE_NAME).is_file():
            raise FileNotFoundError(f"nothing to resume: {out}/{LAST}/{TRAINER_STATE_NAME} does not exist")
        saved = PrmConfig.load(out / LAST / "config.json")
        saved.epochs = max(saved.epochs, config.epochs)
        config = saved
        model = RoVerPrm.from_pretrained(out / LAST, device=device)
        model.config.epochs = config.epochs
        optimizer = make_optimizer(model, config)
        load_optimizer(optimizer, out / LAST)
        try:
            state = json.loads((out / LAST / TRAINER_STATE_NAME).read_text())
            start_epoch, step = int(state["epoch"]), int(state["step"])
        except (json.JSONDecodeError, KeyError, ValueError) as exc:
            raise CheckpointError(f"{out / LAST / TRAINER_STATE_NAME} is corrupt: {exc}") from exc
        history = read_jsonl(out / LOG_NAME)[:start_epoch]
    else:
        torch.manual_seed(config.seed)
        model = RoVerPrm(config, device=device)
        if init_from is not None:
            from rover_drake.checkpoints import check_state_dict

            start = RoVerPrm.from_pretrained(init_from, device="cpu").state_dict()
            own = model.state_dict()
            frozen = frozen_perception(model)
            if perception_from is not None:  # another frozen perception: the checkpoint's own is not compared or kept
                if frozen is None:
                    raise ValueError("perception_from needs a PRM that sees through a Diffusion Policy or a locator "
                                     '(PrmConfig.perception = "dp" or "locator")')
                start, own = ({k: v for k, v in d.items() if not k.startswith(frozen + ".")} for d in (start, own))
            check_state_dict(own, start, f"--init-from {init_from}")  # the same keys and shapes, or a named error
            model.load_state_dict(start, strict=perception_from is None)
            if perception_from is not None:
                load_perception(model, perception_from)
        elif perception_from is not None:
            raise ValueError("perception_from applies to fine-tuning (init_from); a fresh PRM reads its encoders "
                             "from config.perception_checkpoint")
        elif frozen_perception(model) is not None and config.perception_checkpoint:
            load_perception(model, config.perception_checkpoint)
        optimizer = make_optimizer(model, config)
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            (out / LOG_NAME).write_text("")
    n = len(train_data)
    bs = min(config.batch_size, n)
    steps_per_epoch = n // bs if max_steps_per_epoch is None else min(n // bs, max_steps_per_epoch)
    total = steps_per_epoch * config.epochs
    for epoch in range(start_epoch, config.epochs):
        # Per-epoch seeds make a resumed run draw exactly what the uninterrupted one would have.
        torch.manual_seed(config.seed * 100003 + epoch)
        gen = torch.Generator(device=model.device).manual_seed(config.seed * 100003 + epoch)
        order = np.random.default_rng([config.seed, epoch]).permutation(n)
        model.train()
        t0 = time.time()
        sums: dict[str, float] = {}
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}/{config.epochs}", disable=not progress,
                   leave=False)
        for i in bar:
            for g in optimizer.param_groups:
                g["lr"] = lr_at(step, total, config)
            rows = order[i * bs:(i + 1) * bs]
            obs, expert = train_data.batch(rows)
            props = None if train_data.proposals is None else torch.from_numpy(train_data.proposals[rows]).to(
                model.device)
            stats = train_step(model, optimizer, obs, torch.from_numpy(expert).to(model.device), config, gen, props)
            if not math.isfinite(stats["loss"]):
                raise FloatingPointError(f"training loss became {stats['loss']} at step {step}; lower the lr")
            for k, v in stats.items():
                sums[k] = sums.get(k, 0.0) + v
            step += 1
            bar.set_postfix(loss=f"{stats['loss']:.3f}")
        bar.close()
        row = {"epoch": epoch + 1, "step": step, "lr": optimizer.param_groups[0]["lr"],
               **{f"train_{k}": v / max(steps_per_epoch, 1) for k, v in sums.items()},
               **evaluate(model, val_data, config), "epoch_s": time.time() - t0}
        history.append(row)
        log_epoch(row, out / LOG_NAME if out is not None else None, progress)
        if out is not None:
            save_training_checkpoint(out / LAST, model, optimizer, {"epoch": epoch + 1, "step": step},
                                     metadata={"format": "pt", "model": "RoVerPrm"})
            plot_curves(history, out / PLOT_NAME)
    if out is not None:
        model.save_pretrained(out / FINAL)
    model.eval()
    return TrainResult(model, history, out)


def plot_curves(history: list[dict[str, Any]], path: Path) -> None:
    """Training loss and the four validation metrics against epoch (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [r["epoch"] for r in history]
    panels = [("loss", ["train_loss", "train_loss_rew", "train_loss_dir", "train_loss_expert", "val_expert_error"]),
              ("pairwise acc / cosine / spearman", ["val_pairwise_acc", "val_cosine", "val_spearman",
                                                    "val_policy_pairwise_acc", "val_policy_top1",
                                                    "val_policy_cone_pairwise_acc"]),
              ("angle error (deg)", ["val_angle_deg"])]
    fig, axes = plt.subplots(1, len(panels), figsize=(13, 3.6))
    for ax, (title, keys) in zip(axes, panels):
        for key in keys:
            ax.plot(epochs, [r.get(key, float("nan")) for r in history], marker="o", ms=3, label=key)
        ax.set_title(title)
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)


# ----------------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", type=Path, nargs="+",
                     help="folders of demonstrations written by `rover-drake collect` (e.g. one per task)")
    src.add_argument("--synthetic", action="store_true", help="a synthetic problem with a known answer")
    parser.add_argument("--out", type=Path, required=True, help="run folder (checkpoints, metrics.jsonl, curves.png)")
    parser.add_argument("--preset", default="small", help="PrmConfig preset: paper, small, tiny (default small)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a PrmConfig field, e.g. --set k_adapt=0.3 (repeatable)")
    parser.add_argument("--epochs", type=int, help="number of epochs (default: the preset's)")
    parser.add_argument("--batch-size", type=int)
    parser.add_argument("--lr", type=float)
    parser.add_argument("--seed", type=int)
    parser.add_argument("--subsample", type=float, default=0.2, help="fraction of demonstration ticks (paper: 0.2)")
    parser.add_argument("--proposals", type=Path, nargs="+", default=[],
                        help="folders of base-policy proposals recorded on some of the --data folders "
                             "(`rover-drake prm-proposals`), for policy-proposal tuples; set their share with "
                             "--set policy_tuple_fraction=F or cone_tuple_fraction=F")
    parser.add_argument("--perception-checkpoint", type=Path, default=None,
                        help="a checkpoint folder the PRM sees through, frozen: a Diffusion Policy's (its image "
                             "encoders; sets perception=dp, dp_perception.py) or a locator's (`train-locator`'s "
                             "final/; sets perception=locator, locator_perception.py), told apart by its "
                             "config.json; with --init-from it replaces the checkpoint's own")
    parser.add_argument("--val-fraction", type=float, default=0.1, help="episodes held out for validation")
    parser.add_argument("--synthetic-size", type=int, default=4000, help="ticks in the synthetic dataset")
    parser.add_argument("--resume", action="store_true", help="continue from OUT/last")
    parser.add_argument("--init-from", type=Path, default=None,
                        help="fine-tune: start from this PRM checkpoint's weights and config (--preset is ignored; "
                             "--set, --epochs, --lr, --seed override its training settings)")
    parser.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")


def config_from_args(args: argparse.Namespace) -> PrmConfig:
    overrides = dict(parse_override(s, "PrmConfig") for s in args.set)
    if getattr(args, "perception_checkpoint", None) is not None:
        from rover_drake.verifiers.factory import checkpoint_kind

        from .locator_perception import LocatorPerception

        folder = Path(args.perception_checkpoint)
        if not (folder / "config.json").is_file():
            raise FileNotFoundError(f"--perception-checkpoint {folder}: no config.json there (expected a Diffusion "
                                    "Policy or a locator checkpoint folder)")
        if checkpoint_kind(folder) == "locator":  # else a Diffusion Policy's (its config has no kind)
            overrides.update(perception="locator", perception_checkpoint=str(folder),
                             perception_config=LocatorPerception.config_of(folder))
        else:
            from rover_drake.policies.diffusion.configuration_diffusion import DiffusionConfig

            overrides.update(perception="dp", perception_checkpoint=str(folder),
                             perception_config=DiffusionConfig.load(folder / "config.json").to_dict())
    for flag, key in (("epochs", "epochs"), ("batch_size", "batch_size"), ("lr", "lr"), ("seed", "seed")):
        if getattr(args, flag) is not None:
            overrides[key] = getattr(args, flag)
    init = getattr(args, "init_from", None)
    if init is not None:
        return PrmConfig.from_dict({**PrmConfig.load(Path(init) / "config.json").to_dict(), **overrides})
    return PrmConfig.preset(args.preset, **overrides)


def run(args: argparse.Namespace) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    config = config_from_args(args)
    if args.synthetic:
        data = synthetic_steps(args.synthetic_size, image_size=config.image_size, seed=config.seed)
    else:
        data = load_demonstrations(args.data, subsample=args.subsample, seed=config.seed,
                                   image_size=config.image_size, proposals=args.proposals)
    if args.proposals and config.policy_tuple_fraction <= 0 and config.cone_tuple_fraction <= 0:
        print("train-prm: --proposals given but policy_tuple_fraction and cone_tuple_fraction are 0: the proposals "
              "are only validated on")
    train, val = data.split_by_episode(args.val_fraction, seed=config.seed)
    print(f"train-prm: {len(train)} training ticks, {len(val)} validation ticks, preset {config.preset_name}")
    init = getattr(args, "init_from", None)
    result = train_prm(config, train, val, out_dir=args.out, resume=args.resume, device=args.device, init_from=init,
                       perception_from=args.perception_checkpoint if init is not None else None)
    per_task = evaluate_by_task(result.model, val, config)
    (args.out / VAL_BY_TASK_NAME).write_text(json.dumps(per_task, indent=1) + "\n")
    for name, m in per_task.items():
        print(f"  {name:>12}: " + ", ".join(f"{k}={m[k]:.3f}" for k in
                                              ("val_pairwise_acc", "val_cosine", "val_angle_deg", "val_spearman",
                                               "val_policy_pairwise_acc", "val_policy_top1",
                                               "val_policy_cone_pairwise_acc") if k in m))
    last = result.history[-1] if result.history else {}
    print(f"train-prm: done; model in {args.out / FINAL}; final "
          + ", ".join(f"{k}={last[k]:.3f}" for k in ("val_pairwise_acc", "val_cosine", "val_spearman") if k in last))
    return 0
