"""`DiffusionPolicy`: the base-policy protocol (rover_drake/policies/base.py) over a `DiffusionModel`.

    policy = DiffusionPolicy.from_pretrained("runs/dp/final")
    chunks = policy.predict_action(obs, n=8, rng=np.random.default_rng(0))   # [8, n_action_steps, 7]

History contract (n_obs_steps = To > 1): obs["overhead"], obs["wrist"] are uint8 `[To, H, W, 3]` and obs["state"]
float32 `[To, 8]`, oldest first; the caller repeats the first observation at the start of an episode. The
single-step form (`[H, W, 3]` / `[8]`) is also accepted and is repeated To times (no motion cue).

Each call encodes the observation once and draws the N proposals from N noise draws in one batched DDIM call.
The initial noise comes from the numpy `rng` and DDIM runs with eta = 0, so the proposals are a pure function of
(observation, rng state). Actions are unnormalized with the checkpoint's statistics and clipped to [-1, 1].
Non-finite proposals are never returned: each is replaced by the (clipped) mean of the finite proposals of the
same call; if none is finite, FloatingPointError is raised.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from rover_drake.interfaces import ACTION_DIM, CAMERAS, STATE_DIM

from .configuration_diffusion import DiffusionConfig
from .modeling_diffusion import DiffusionModel, prepare_images


class DiffusionPolicy:
    """World-frame chunked base policy: `predict_action(obs, n, rng) -> [n, Ta, 7]`.

    `action_steps` (Ta, the executed chunk length) defaults to the config's `n_action_steps`; it is an inference
    choice (training does not depend on it), so it can be tuned on validation seeds without retraining.

    `time_major` (default True) runs the U-Net at inference in its time-major form (`time_major.py`), 1.5-1.8x
    faster at N = 8 on one CPU core, its actions within about 1e-6 of PyTorch's layers (`time_major=False`). Such
    differences can change an episode's outcome only at chaotic moments (a release, a grasp).
    """

    frame = "world"

    def __init__(self, model: DiffusionModel | DiffusionConfig | None = None,
                 device: str | torch.device | None = None, action_steps: int | None = None,
                 time_major: bool = True):
        if model is None or isinstance(model, DiffusionConfig):
            model = DiffusionModel(model, device=device)
        elif not isinstance(model, DiffusionModel):
            raise ValueError(f"DiffusionPolicy needs a DiffusionModel or DiffusionConfig, got {type(model).__name__}")
        elif device is not None:
            model = model.to(device)
        self.model = model.eval()
        self.config = model.config
        self.n_obs_steps = model.config.n_obs_steps
        longest = model.config.horizon - model.config.n_obs_steps + 1  # predicted actions from the current tick on
        ta = model.config.n_action_steps if action_steps is None else action_steps
        if isinstance(ta, bool) or int(ta) != ta or not 1 <= ta <= longest:
            raise ValueError(f"action_steps must be an integer in [1, {longest}] (horizon {model.config.horizon}, "
                             f"n_obs_steps {model.config.n_obs_steps}), got {action_steps!r}")
        self.chunk_length = int(ta)
        if not isinstance(time_major, bool):
            raise ValueError(f"time_major must be True or False, got {time_major!r}")
        self.time_major = time_major

    def with_action_steps(self, action_steps: int | None) -> "DiffusionPolicy":
        """The same weights executing `action_steps` per chunk (None: the config's)."""
        return DiffusionPolicy(self.model, action_steps=action_steps, time_major=self.time_major)

    def with_time_major(self, time_major: bool) -> "DiffusionPolicy":
        """The same weights and chunk length, the U-Net in its time-major form or PyTorch's layers."""
        return DiffusionPolicy(self.model, action_steps=self.chunk_length, time_major=time_major)

    @property
    def device(self) -> torch.device:
        return self.model.device

    # ------------------------------------------------------------------ inputs
    def _prepare(self, obs: Mapping[str, Any]) -> tuple[dict[str, torch.Tensor], torch.Tensor, str]:
        """Check one observation dict and return images `[1, To, S, S, 3]` uint8, state `[1, To, 8]`, text."""
        to = self.n_obs_steps
        form = f"uint8 [H, W, 3] or [{to}, H, W, 3] (n_obs_steps={to}, oldest first)"
        if not isinstance(obs, Mapping):
            raise ValueError(f"obs must be a dict with 'overhead', 'wrist', 'state', 'instruction'; "
                             f"got {type(obs).__name__}")
        missing = [k for k in (*CAMERAS, "state", "instruction") if k not in obs]
        if missing:
            raise ValueError(f"obs is missing {missing}; expected keys 'overhead', 'wrist' ({form}), "
                             f"'state' (float [8] or [{to}, 8]) and 'instruction' (str)")
        if not isinstance(obs["instruction"], str):
            raise ValueError(f"obs['instruction'] must be a str, got {type(obs['instruction']).__name__}")
        images, history = {}, None
        for cam in CAMERAS:
            x = np.asarray(obs[cam])
            if x.dtype != np.uint8:
                raise ValueError(f"obs[{cam!r}] must be {form}; got dtype {x.dtype}")
            if x.ndim == 3 and x.shape[-1] == 3:
                hist = False
                x = np.broadcast_to(x[None], (to, *x.shape))
            elif x.ndim == 4 and x.shape[0] == to and x.shape[-1] == 3:
                hist = True
            else:
                raise ValueError(f"obs[{cam!r}] must be {form}; got shape {x.shape}")
            if min(x.shape[1:3]) < 1:
                raise ValueError(f"obs[{cam!r}] has an empty image, shape {x.shape}")
            if history is not None and hist != history:
                raise ValueError("obs['overhead'] and obs['wrist'] must both be single images or both histories "
                                 f"of n_obs_steps={to}")
            history = hist
            images[cam] = prepare_images(np.ascontiguousarray(x), cam, self.config)[None]
        s = np.asarray(obs["state"])
        if not np.issubdtype(s.dtype, np.number):
            raise ValueError(f"obs['state'] must be numbers, got dtype {s.dtype}")
        s = s.astype(np.float32)
        if s.shape == (STATE_DIM,) and not history:
            s = np.broadcast_to(s[None], (to, STATE_DIM))
        elif s.shape != (to, STATE_DIM) or not history:
            want = f"[{to}, {STATE_DIM}] (with camera histories)" if history else f"[{STATE_DIM}] (with single images)"
            raise ValueError(f"obs['state'] must be float {want}; got shape {s.shape}")
        if not np.all(np.isfinite(s)):
            raise ValueError("obs['state'] contains NaN or inf")
        return images, torch.from_numpy(np.ascontiguousarray(s))[None], obs["instruction"]

    # ----------------------------------------------------------------- predict
    @torch.inference_mode()
    def predict_action(self, obs: Mapping[str, Any], n: int, rng: np.random.Generator) -> np.ndarray:
        """n proposals `[n, Ta, 7]` (Ta = `chunk_length`; float64, in [-1, 1], finite) for one observation."""
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        n = int(n)
        images, state, text = self._prepare(obs)
        cond = self.model.encode_observations(images, state, [text])  # [1, G], encoded once
        cfg = self.config
        noise = torch.from_numpy(rng.standard_normal((n, cfg.horizon, ACTION_DIM)).astype(np.float32))
        actions = self.model.sample(cond, noise, time_major=self.time_major)  # [n, Tp, Da]
        start = cfg.n_obs_steps - 1  # the action at the current (last observed) tick
        chunk = actions[:, start:start + self.chunk_length].double().cpu().numpy()  # [n, Ta, Da]
        return finite_clipped(chunk)

    # --------------------------------------------------------------- save/load
    def save_pretrained(self, folder: str | Path, weights_dtype: torch.dtype | None = None) -> Path:
        return self.model.save_pretrained(folder, weights_dtype)

    @classmethod
    def from_pretrained(cls, folder: str | Path, device: str | torch.device | None = None,
                        action_steps: int | None = None) -> "DiffusionPolicy":
        return cls(DiffusionModel.from_pretrained(folder, device=device), action_steps=action_steps)


def finite_clipped(chunk: np.ndarray) -> np.ndarray:
    """Clip `[n, Ta, 7]` to [-1, 1]; a proposal with any NaN/inf becomes the mean of the finite ones (clipped).

    Raises FloatingPointError when no proposal is finite (a broken checkpoint or input).
    """
    ok = np.isfinite(chunk).all(axis=(1, 2))
    if not ok.all():
        if not ok.any():
            raise FloatingPointError(f"all {len(chunk)} Diffusion Policy proposals are NaN/inf; "
                                     "the checkpoint or the observation is broken")
        chunk = chunk.copy()
        chunk[~ok] = np.clip(chunk[ok], -1.0, 1.0).mean(axis=0)
    return np.clip(chunk, -1.0, 1.0)
