"""A trained PRM's held-out metrics on a collection with recorded proposals, split as `train-prm` splits it, so
that a checkpoint trained without proposals (or before a metric existed) reads on the same ticks as a new run's
`val_by_task.json`:

    python research/prm_locator/held_out_ranking.py --verifier models/checkpoints/prm_locator_hue \
        --data D/*_seen_8000 --proposals P/*_seen_8000 --out held_out.json

The split and the subsample use the checkpoint's seed, as `train-prm` did (--subsample and --val-fraction must be
the run's)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--verifier", type=Path, required=True, help="a PRM checkpoint folder")
    p.add_argument("--data", type=Path, nargs="+", required=True)
    p.add_argument("--proposals", type=Path, nargs="+", required=True)
    p.add_argument("--subsample", type=float, default=0.2)
    p.add_argument("--val-fraction", type=float, default=0.1)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    torch.set_num_threads(1)

    from rover_drake.verifiers.prm.dataset import load_demonstrations
    from rover_drake.verifiers.prm.modeling_prm import RoVerPrm
    from rover_drake.verifiers.prm.train import evaluate_by_task

    model = RoVerPrm.from_pretrained(args.verifier)
    config = model.config
    data = load_demonstrations(args.data, subsample=args.subsample, seed=config.seed, image_size=config.image_size,
                               proposals=args.proposals)
    _, val = data.split_by_episode(args.val_fraction, seed=config.seed)
    out = {"verifier": str(args.verifier), "metrics": evaluate_by_task(model, val, config)}
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    for name, m in out["metrics"].items():
        print(f"{name:>12}: " + ", ".join(f"{k}={v:.3f}" for k, v in m.items() if k.startswith("val_")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
