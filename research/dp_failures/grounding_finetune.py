"""Can the shipped DP's overhead encoder learn which block the words name, given a focused signal?

    python docs/results/dp_failures/grounding_finetune.py --train FRAMES/train.npz --val FRAMES/val.npz \
        --json docs/results/dp_failures/grounding_finetune.json

From the shipped weights, the overhead encoder, the instruction encoder and the grounding head are trained on the
grounding loss alone (the named block's start xy, first frames only), in two arms of equal steps and seed:
  plain           each frame with its own instruction
  counterfactual  half of every batch the same frames with the instruction rewritten to name the other block,
                  whose xy is then the target (words are the only cue that tells the two apart)
Reported on held-out validation scenes: how often the estimate lies nearer the other block (the DP card's test),
with the own and with the counterfactual instruction, before and after.
"""
import argparse
import copy
import json
import time
from pathlib import Path

import numpy as np
import torch

from rover_drake.policies.diffusion.modeling_diffusion import GROUNDING_CENTER, GROUNDING_SCALE, prepare_images
from rover_drake.policies.diffusion.policy_diffusion import DiffusionPolicy


def features(model, overhead: torch.Tensor, texts) -> torch.Tensor:
    """The current tick's overhead feature `[B, F]` (what the grounding head reads)."""
    text = model.text(list(texts))
    x = overhead.permute(0, 3, 1, 2).float().div_(127.5).sub_(1.0).contiguous(memory_format=torch.channels_last)
    return model.encoders["overhead"](x, text if model.config.image_film else None)


def estimate(model, overhead, texts) -> np.ndarray:
    pred = model.grounding(features(model, overhead, texts))[:, :2]
    return pred.detach().numpy() * GROUNDING_SCALE + np.asarray(GROUNDING_CENTER)


def nearer_other(xy, named, other) -> int:
    return int((np.linalg.norm(xy - other, axis=1) < np.linalg.norm(xy - named, axis=1)).sum())


def evaluate(model, val) -> dict:
    model.eval()
    with torch.no_grad():
        own, cf = [], []
        for i in range(0, len(val["seed"]), 50):
            s = slice(i, i + 50)
            own.append(estimate(model, val["img"][s], val["instruction"][s]))
            cf.append(estimate(model, val["img"][s], val["counterfactual"][s]))
    own, cf = np.concatenate(own), np.concatenate(cf)
    n = len(own)
    return {"scenes": n,
            "own_words_nearer_other": nearer_other(own, val["named_xy"], val["other_xy"]),
            # with the other block named, the right answer is the other block
            "swapped_words_nearer_wrong": nearer_other(cf, val["other_xy"], val["named_xy"]),
            "own_error_cm_median": float(100 * np.median(np.linalg.norm(own - val["named_xy"], axis=1)))}


def load(path, config):
    d = dict(np.load(path))
    d["img"] = prepare_images(d["overhead"], "overhead", config)  # [N, S, S, 3] uint8
    d["instruction"] = [str(t) for t in d["instruction"]]
    d["counterfactual"] = [str(t) for t in d["counterfactual"]]
    return d


def train(model, data, counterfactual: bool, steps: int, batch: int, lr: float, seed: int, log) -> None:
    params = [p for name, p in model.named_parameters()
              if name.startswith(("encoders.overhead.", "text.", "grounding."))]
    for p in model.parameters():
        p.requires_grad_(False)
    for p in params:
        p.requires_grad_(True)
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=1e-6)
    rng = np.random.default_rng(seed)
    n = len(data["seed"])
    center = torch.tensor(GROUNDING_CENTER, dtype=torch.float32)
    model.train()
    for step in range(steps):
        idx = rng.choice(n, batch, replace=False)
        texts = [data["instruction"][i] for i in idx]
        target = torch.from_numpy(data["named_xy"][idx])
        img = data["img"][idx]
        if counterfactual:  # the second half: the same frames, the other block named
            h = batch // 2
            texts = texts[:h] + [data["counterfactual"][i] for i in idx[:h]]
            target = torch.cat([target[:h], torch.from_numpy(data["other_xy"][idx[:h]])])
            img = torch.cat([img[:h], img[:h]])
        pred = model.grounding(features(model, img, texts))[:, :2]
        loss = ((pred - (target - center) / GROUNDING_SCALE) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 50 == 0 or step == steps - 1:
            log(f"  step {step} loss {loss.item():.4f}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--train", type=Path, required=True)
    ap.add_argument("--val", type=Path, required=True)
    ap.add_argument("--json", type=Path, required=True)
    ap.add_argument("--checkpoint", default="models/checkpoints/dp")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--arms", nargs="+", default=["plain", "counterfactual"])
    a = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    base = DiffusionPolicy.from_pretrained(a.checkpoint).model.float()
    tr, va = load(a.train, base.config), load(a.val, base.config)
    res = {"checkpoint": a.checkpoint, "train_scenes": len(tr["seed"]), "val_scenes": len(va["seed"]),
           "val_seeds": [int(va["seed"].min()), int(va["seed"].max())], "steps": a.steps, "batch": a.batch,
           "lr": a.lr, "before": evaluate(base, va)}
    print("before", res["before"], flush=True)
    for arm in a.arms:
        model = copy.deepcopy(base)
        torch.manual_seed(0)
        t0 = time.perf_counter()
        train(model, tr, arm == "counterfactual", a.steps, a.batch, a.lr, 0, lambda s: print(s, flush=True))
        res[arm] = {**evaluate(model, va), "train_s": time.perf_counter() - t0}
        print(arm, res[arm], flush=True)
        a.json.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
