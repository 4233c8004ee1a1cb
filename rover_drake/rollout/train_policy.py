"""`rover-drake train-policy`: the Diffusion Policy's training loop (`rover_drake.policies.diffusion.train`) with
closed-loop rollout checks in the station (`rover_drake.rollout.checks`). Parsing and wiring only.

    rover-drake train-policy --data demos/pick_place demos/push_button demos/stack_bowls --out runs/dp
    rover-drake train-policy ... --resume                        # continue from RUN/last, exactly
    rover-drake train-policy ... --init runs/dp/last --out runs/dp2   # a new schedule from another run's weights
    rover-drake train-policy ... --rollout-every 10 --rollout-episodes 6   # closed-loop success in the log
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from rover_drake.policies.diffusion.configuration_diffusion import DiffusionConfig
from rover_drake.policies.diffusion.train import FINAL, LAST, load_demonstrations, train_policy
from rover_drake.checkpoints import CONFIG_NAME, parse_override
from rover_drake.rollout.checks import policy_success


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, nargs="+", required=True,
                        help="folders of demonstrations written by `rover-drake collect`")
    parser.add_argument("--out", type=Path, required=True, help="run folder (checkpoints, metrics.jsonl, curves.png)")
    parser.add_argument("--preset", default="default", help="DiffusionConfig preset: default, paper, tiny")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a DiffusionConfig field, e.g. --set image_size=96 (repeatable)")
    parser.add_argument("--epochs", type=int, help="number of epochs (default: the preset's)")
    parser.add_argument("--batch-size", type=int)
    parser.add_argument("--lr", type=float)
    parser.add_argument("--seed", type=int)
    parser.add_argument("--val-fraction", type=float, default=0.1, help="episodes held out for the validation loss")
    parser.add_argument("--resume", action="store_true", help="continue from OUT/last")
    parser.add_argument("--init", type=Path, default=None, metavar="CKPT",
                        help="start a new run (new optimizer and LR schedule) from the weights in CKPT, e.g. "
                             "another run's last/ folder")
    parser.add_argument("--init-fresh", nargs="+", default=[], metavar="PREFIX",
                        help="with --init: modules (tensor-name prefixes, e.g. text.) that keep their new "
                             "initialization instead of the checkpoint's; every other tensor must match")
    parser.add_argument("--rollout-every", type=int, default=0, metavar="K",
                        help="every K epochs run closed-loop rollouts on validation seeds (0: never)")
    parser.add_argument("--rollout-episodes", type=int, default=4, metavar="R", help="episodes per rollout check")
    parser.add_argument("--rollout-max-steps", type=int, default=None, help="cap ticks per rollout episode")
    parser.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")


def config_from_args(args: argparse.Namespace) -> DiffusionConfig:
    overrides = dict(parse_override(s, "DiffusionConfig") for s in args.set)
    for flag in ("epochs", "batch_size", "lr", "seed"):
        if getattr(args, flag) is not None:
            overrides[flag] = getattr(args, flag)
    return DiffusionConfig.preset(args.preset, **overrides)


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(max(1, args.threads))
    config = config_from_args(args)
    if args.resume and (args.out / LAST / CONFIG_NAME).is_file():
        config_for_data = DiffusionConfig.load(args.out / LAST / CONFIG_NAME)  # the saved image size wins
    else:
        config_for_data = config
    data = load_demonstrations(args.data, config_for_data)
    train, val = data.split_by_episode(args.val_fraction, seed=config_for_data.seed)
    print(f"train-policy: {train.num_episodes} training episodes ({len(train)} windows), {val.num_episodes} "
          f"validation episodes ({len(val)} windows), preset {config.preset_name}")
    def rollout(policy, sources):
        return policy_success(policy, sources, args.rollout_episodes, max_steps=args.rollout_max_steps)

    result = train_policy(config, train, val, out_dir=args.out, resume=args.resume, device=args.device,
                          rollout_every=args.rollout_every, rollout=rollout,
                          init_from=args.init, init_fresh=args.init_fresh)
    last = result.history[-1] if result.history else {}
    print(f"train-policy: done; policy in {args.out / FINAL}; final "
          + ", ".join(f"{k}={last[k]:.4g}" for k in ("train_loss", "val_loss", "rollout_success") if k in last))
    return 0
