"""The benchmark's baselines (`rover-drake bench prm`): scoring without the full prefix cache.

`score_feature_cache` keeps the encoder features but re-runs the whole transformer per candidate;
`score_no_cache` re-encodes perception for every candidate, as the paper's uncached baseline. Both take the model
as their first argument and must agree with `RoVerPrm.score` (tested).
"""

from __future__ import annotations

from typing import Any, Mapping

import torch

from rover_drake.interfaces import CAMERAS
from rover_drake.verifiers.prm.modeling_prm import PerceptionCache, _as_tensor, validate_actions


@torch.inference_mode()
def score_feature_cache(model, cache: PerceptionCache, actions: Any,
                        chunk_size: int = 256) -> tuple[torch.Tensor, torch.Tensor]:
    """Baseline with encoder features cached only: the full sequence re-runs the transformer per candidate."""
    model._check_cache(cache)
    a = validate_actions(actions).to(model.device)
    was_training = model.training
    model.eval()
    try:
        rewards, dirs = [], []
        for start in range(0, a.shape[0], chunk_size):
            chunk = a[start:start + chunk_size]
            suffix = model._suffix_embeds(model.action_encode(chunk))
            prefix = cache.prefix_embeds.unsqueeze(0).expand(chunk.shape[0], -1, -1)
            r, d, _ = model._transformer(prefix, suffix)
            rewards.append(r)
            dirs.append(d)
    finally:
        model.train(was_training)
    return torch.cat(rewards), torch.cat(dirs)


@torch.inference_mode()
def score_no_cache(model, obs: Mapping[str, Any], actions: Any,
                   chunk_size: int = 16) -> tuple[torch.Tensor, torch.Tensor]:
    """The paper's baseline: perception re-encoded for every candidate (the full forward per candidate)."""
    model._check_obs(obs, batched=False)
    a = validate_actions(actions)
    single = {c: _as_tensor(obs[c], c) for c in (*CAMERAS, "state")}
    was_training = model.training
    model.eval()
    try:
        rewards, dirs = [], []
        for start in range(0, a.shape[0], chunk_size):
            chunk = a[start:start + chunk_size]
            n = chunk.shape[0]
            batch = {k: v.unsqueeze(0).expand(n, *v.shape) for k, v in single.items()}
            batch["instruction"] = [obs["instruction"]] * n
            r, d = model.forward(batch, chunk.unsqueeze(1))
            rewards.append(r[:, 0])
            dirs.append(d[:, 0])
    finally:
        model.train(was_training)
    return torch.cat(rewards), torch.cat(dirs)

