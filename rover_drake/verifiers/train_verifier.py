"""`rover-drake train-verifier`: train a locator, then a PRM that sees through it, frozen, in one run folder.

    rover-drake collect --task pick_place --episodes 250 --seed 6000 --policy-checkpoint DP --out D/pp   (and so on)
    rover-drake train-verifier --data D/* --out RUN                      (rerun the same line to resume)

1. `RUN/locator/`: `train-locator` on the folders (they must record object poses).
2. `RUN/prm/`: `train-prm` on the same folders with `--perception-checkpoint RUN/locator/final` (perception
   "locator"), at the locator's image size.

`RUN/prm/final` is the verifier (`--verifier RUN/prm/final`). A finished stage is skipped and an interrupted one
resumes from its last epoch, so that rerunning the command continues where it stopped; the settings are then read
back from the stages' own folders. `RUN/timings.json` records each stage's wall seconds (of its last run).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

LOCATOR, PRM, TIMINGS = "locator", "prm", "timings.json"


def _record(out: Path, stage: str, seconds: float) -> None:
    path = out / TIMINGS
    data = json.loads(path.read_text()) if path.is_file() else {}
    data[stage] = round(seconds, 1)
    path.write_text(json.dumps(data, indent=1) + "\n")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, nargs="+", required=True,
                        help="episode folders that record object poses (`rover-drake collect`, on-policy with "
                             "--policy-checkpoint)")
    parser.add_argument("--out", type=Path, required=True, help="run folder (locator/, prm/, timings.json)")
    parser.add_argument("--colour-grounding", choices=("off", "add", "replace"), default="off",
                        help="the locator's colour words from their RGB (LocatorConfig.colour_grounding)")
    parser.add_argument("--hue-rotation", type=float, default=None, metavar="P",
                        help="the share of the locator's rows trained hue-rotated (train-locator --hue-rotation; needs "
                             "--colour-grounding add or replace)")
    parser.add_argument("--epochs-locator", type=int, default=None, help="locator epochs (train-locator's default)")
    parser.add_argument("--epochs-head", type=int, default=None, help="locator head epochs (train-locator's default)")
    parser.add_argument("--prm-preset", default="small", help="PrmConfig preset (default small)")
    parser.add_argument("--prm-set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a PrmConfig field (repeatable), as train-prm --set")
    parser.add_argument("--prm-epochs", type=int, default=None, help="PRM epochs (default: the preset's)")
    parser.add_argument("--subsample", type=float, default=0.2, help="share of the ticks the PRM trains on")
    parser.add_argument("--val-fraction", type=float, default=0.1, help="PRM episodes held out for validation")
    parser.add_argument("--seed", type=int, default=None, help="both stages' seed")
    parser.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")


def run(args: argparse.Namespace) -> int:
    import torch

    from rover_drake.verifiers.locator.configuration_locator import LocatorConfig
    from rover_drake.verifiers.locator.train_locator import (FINAL, LAST, LocatorTrainConfig, TRAIN_CONFIG_NAME,
                                                             train_locator)
    from rover_drake.verifiers.prm import train as prm_train

    torch.set_num_threads(max(1, args.threads))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    loc_dir, prm_dir = out / LOCATOR, out / PRM
    if not (loc_dir / FINAL / "config.json").is_file():
        t0 = time.time()
        resume = (loc_dir / TRAIN_CONFIG_NAME).is_file() and (loc_dir / LAST).is_dir()
        overrides = {k: v for k, v in (("epochs_locator", args.epochs_locator), ("epochs_head", args.epochs_head),
                                       ("seed", args.seed), ("hue_rotation", args.hue_rotation)) if v is not None}
        print(f"train-verifier: {'resuming' if resume else 'training'} the locator in {loc_dir}", flush=True)
        train_locator(args.data, loc_dir, None if resume else LocatorTrainConfig(**overrides),
                      model_config=None if resume else LocatorConfig.from_scenario(
                          colour_grounding=args.colour_grounding),
                      resume=resume, progress=False, device=args.device)
        _record(out, LOCATOR, time.time() - t0)
    if not (prm_dir / prm_train.FINAL / "config.json").is_file():
        t0 = time.time()
        locator = LocatorConfig.load(loc_dir / FINAL / "config.json")
        argv = ["--data", *map(str, args.data), "--out", str(prm_dir), "--preset", args.prm_preset,
                "--perception-checkpoint", str(loc_dir / FINAL), "--set", f"image_size={locator.image_size}",
                "--subsample", str(args.subsample), "--val-fraction", str(args.val_fraction),
                "--threads", str(max(1, args.threads))]
        for item in args.prm_set:
            argv += ["--set", item]
        for flag, value in (("--epochs", args.prm_epochs), ("--seed", args.seed), ("--device", args.device)):
            if value is not None:
                argv += [flag, str(value)]
        if (prm_dir / prm_train.LAST / "trainer_state.json").is_file():
            argv.append("--resume")
        parser = argparse.ArgumentParser(prog="train-prm")
        prm_train.add_arguments(parser)
        print(f"train-verifier: training the PRM in {prm_dir} through the locator {loc_dir / FINAL}", flush=True)
        prm_train.run(parser.parse_args(argv))
        _record(out, PRM, time.time() - t0)
    print(f"train-verifier: done; the verifier is {prm_dir / prm_train.FINAL} (--verifier {prm_dir / prm_train.FINAL})")
    return 0
