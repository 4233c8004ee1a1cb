"""The RoVer process reward model: a GPT-2-style verifier with a per-tick perception cache.

Token order (causal attention, so every observation token comes before the action and the queries):

    [text, state, overhead global, overhead latents x9, wrist global, wrist latents x9 | action, reward q, dir q]

(with perception "dp", one token per camera: [text, state, overhead, wrist | action, reward q, dir q]; with
perception "locator", the frozen locator's four: [text, state, geometry, object, place, estimates | ...]; with
`proposal_context`, the summary of the base policy's proposals ends the prefix: [..., wrist, proposals | ...]).

`pre_encode(obs)` runs the encoders and the transformer over the observation prefix once per control tick and keeps
every layer's prefix keys and values (`PerceptionCache`). `score(cache, actions[K, 7])` then runs only the three
suffix tokens of all K candidates through the layers in batched GEMMs. Because the prefix never attends to the
suffix, this is exactly the full forward (`forward`), which re-runs everything per candidate. A PRM with
`proposal_context` also needs the tick's proposals: `condition(cache, proposals)` (or `pre_encode(obs, proposals=)`)
appends their token to the cached prefix before any `score`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rover_drake.checkpoints import CONFIG_NAME, WEIGHTS_NAME, atomic_folder, load_weights_folder, save_tensors

from .configuration_prm import CAMERAS, POSE_DIM, PrmConfig, check_score_form
from .encoders import (IMAGE_MEAN, IMAGE_STD, ByteTokenizer, TextEncoder, VisionEncoder, freeze_module,
                       load_encoder_weights)
from rover_drake.precision import check_dtype_name, resolve_dtype
from .cached_scoring import lowp_twin, score_suffix, score_suffix_fp32, suffix_weights
from .resampler import PerceiverResampler


def default_device() -> torch.device:
    """CUDA when present, else the CPU."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


class GptBlock(nn.Module):
    """GPT-2 pre-LN block with a fused QKV projection (`c_attn`)."""

    def __init__(self, hidden: int, heads: int, ffn_mult: int, dropout: float):
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.ln_1 = nn.LayerNorm(hidden)
        self.c_attn = nn.Linear(hidden, 3 * hidden)
        self.c_proj = nn.Linear(hidden, hidden)
        self.ln_2 = nn.LayerNorm(hidden)
        self.c_fc = nn.Linear(hidden, ffn_mult * hidden)
        self.mlp_proj = nn.Linear(ffn_mult * hidden, hidden)
        self.drop = nn.Dropout(dropout)

    def qkv(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """[B, T, H] -> q, k, v each [B, heads, T, d]."""
        b, t, h = x.shape
        out = self.c_attn(self.ln_1(x)).view(b, t, 3, self.heads, h // self.heads).permute(2, 0, 3, 1, 4)
        return out[0], out[1], out[2]

    def finish(self, x: torch.Tensor, attn: torch.Tensor) -> torch.Tensor:
        """Residual attention output, then the MLP. `attn`: [B, heads, T, d]."""
        b, t, h = x.shape
        x = x + self.drop(self.c_proj(attn.transpose(1, 2).reshape(b, t, h)))
        return x + self.drop(self.mlp_proj(F.gelu(self.c_fc(self.ln_2(x)))))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        q, k, v = self.qkv(x)
        a = F.scaled_dot_product_attention(q, k, v, is_causal=True, dropout_p=self.dropout if self.training else 0.0)
        return self.finish(x, a)


@dataclass
class PerceptionCache:
    """One control tick's observation, encoded once and shared by every candidate action.

    `prefix_embeds` [P, H]: the observation tokens entering the transformer (the feature-level cache);
    `keys` / `values` [L, heads, P, d]: each layer's prefix keys and values (the full prefix cache);
    `query_qkv0` [2, 3H]: layer 0's QKV of the two query tokens, which does not depend on the candidate.
    """

    prefix_embeds: torch.Tensor
    keys: torch.Tensor
    values: torch.Tensor
    query_qkv0: torch.Tensor
    weights_version: int
    expert: torch.Tensor | None = None  # [6]: the expert head's pose estimate, where the model has one
    context: torch.Tensor | None = None  # [2 * 6]: the proposals' summary in the prefix (`condition`), if any
    dtype: torch.dtype = torch.float32  # what the prefix ran in (`condition` runs its token the same way)
    _lowp: dict = field(default_factory=dict, repr=False)

    @property
    def device(self) -> torch.device:
        return self.keys.device

    def as_dtype(self, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Keys, values and layer-0 query QKV in `dtype` (low-precision copies are made once and kept)."""
        if dtype == self.keys.dtype:
            return self.keys, self.values, self.query_qkv0
        if dtype not in self._lowp:
            self._lowp[dtype] = (self.keys.to(dtype), self.values.to(dtype), self.query_qkv0.to(dtype))
        return self._lowp[dtype]


def proposal_summary(proposals: torch.Tensor) -> torch.Tensor:
    """The proposal-context input: proposals [B, N, 7] -> [B, 12], the per-dimension mean and spread (population
    std) of their poses, clipped to [-1, 1] as RoVer clips what it scores."""
    pose = proposals[..., :POSE_DIM].float().clamp(-1.0, 1.0)
    return torch.cat([pose.mean(1), pose.std(1, correction=0)], dim=-1)


def _as_tensor(x: Any, name: str) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.detach()
    if isinstance(x, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(x))
    if isinstance(x, (list, tuple)):
        try:
            return torch.as_tensor(np.asarray(x))
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{name} must be an array, got an irregular {type(x).__name__}") from exc
    raise ValueError(f"{name} must be a numpy array or torch tensor, got {type(x).__name__}")


def validate_actions(actions: Any, batch_shape: tuple[int, ...] | None = None, name: str = "actions") -> torch.Tensor:
    """Check candidate actions: float [..., 7], finite, at least one. Returns a float32 tensor."""
    a = _as_tensor(actions, name)
    if a.dtype == torch.bool or not (a.is_floating_point() or a.dtype in (torch.int32, torch.int64)):
        raise ValueError(f"{name} must be a float array, got dtype {a.dtype}")
    a = a.float()
    if batch_shape is None:
        if a.ndim != 2 or a.shape[1] != 7:
            raise ValueError(f"{name} must have shape [K, 7] (K candidates of [dx,dy,dz,drx,dry,drz,g]), "
                             f"got {tuple(a.shape)}")
    else:
        if a.ndim != len(batch_shape) + 2 or tuple(a.shape[: len(batch_shape)]) != tuple(batch_shape) \
                or a.shape[-1] != 7:
            raise ValueError(f"{name} must have shape [B, K, 7] with B={batch_shape[0]}, got {tuple(a.shape)}")
    if a.numel() == 0:
        raise ValueError(f"{name} is empty: expected at least one candidate of shape [7]")
    if not torch.isfinite(a).all():
        bad = (~torch.isfinite(a)).nonzero()[0].tolist()
        raise ValueError(f"{name} contains NaN or inf (first at index {bad}); candidates must be finite")
    return a


class RoVerPrm(nn.Module):
    """RoVer's process reward model R_phi(h, a) -> (reward r, unit direction u_hat in the 6-D pose subspace)."""

    def __init__(self, config: PrmConfig | None = None, device: str | torch.device | None = None,
                 dtype: str | torch.dtype = "auto"):
        """`dtype`: what `pre_encode` / `score` run in when their caller passes none: "auto" (bf16 where it is
        native, else fp32; see `rover_drake.precision`), "fp32" (exact) or "bf16"."""
        super().__init__()
        cfg = config or PrmConfig.preset("small")
        cfg.validate()
        self.config = cfg
        h = cfg.hidden_size
        self.tokenizer = ByteTokenizer(cfg.text_max_len)
        # perception: the paper's ViT + resampler, or a Diffusion Policy's frozen encoders (dp_perception.py)
        self.vision = self.resampler = self.camera_global = self.camera_latents = None
        self.dp_perception = self.camera_feature = None
        self.locator_perception = self.locator_tokens = None
        if cfg.perception == "locator":
            from .locator_perception import GEOMETRY_DIM, LOCATOR_TOKENS, LocatorPerception

            self.locator_perception = LocatorPerception(cfg.perception_config)
            width, est = self.locator_perception.width, self.locator_perception.estimates_dim
            dims = {"geometry": GEOMETRY_DIM, "estimates": est}
            self.locator_tokens = nn.ModuleDict({t: nn.Linear(dims.get(t, width), h) for t in LOCATOR_TOKENS})
        elif cfg.perception == "dp":
            from .dp_perception import DpPerception

            self.dp_perception = DpPerception(cfg.perception_config)
            self.camera_feature = nn.ModuleDict({c: nn.Linear(self.dp_perception.width, h) for c in CAMERAS})
        else:
            self.vision = VisionEncoder(cfg.image_size, cfg.patch_size, cfg.vision_width, cfg.vision_layers,
                                        cfg.vision_heads)
            self.resampler = PerceiverResampler(cfg.vision_width, cfg.resampler_depth, cfg.resampler_dim_head,
                                                cfg.resampler_heads, cfg.resampler_latents)
            self.camera_global = nn.ModuleDict({c: nn.Linear(cfg.vision_width, h) for c in CAMERAS})
            self.camera_latents = nn.ModuleDict({c: nn.Linear(cfg.vision_width, h) for c in CAMERAS})
        self.text = TextEncoder(cfg.text_max_len, cfg.text_width, cfg.text_layers, cfg.text_heads,
                                cfg.text_embed_dim)
        self.text_proj = nn.Linear(cfg.text_embed_dim, h)
        self.state_embed = nn.Linear(cfg.state_dim, h)
        self.context_embed = nn.Linear(2 * POSE_DIM, h) if cfg.proposal_context else None
        # action channel: embedding, then the Action Amplifier H -> 2H -> H (GELU, LayerNorm)
        self.action_embed = nn.Linear(cfg.action_dim, h)
        self.amplifier = nn.Sequential(nn.Linear(h, 2 * h), nn.GELU(), nn.Linear(2 * h, h), nn.LayerNorm(h))
        self.reward_query = nn.Parameter(torch.randn(h) * 0.02)
        self.direction_query = nn.Parameter(torch.randn(h) * 0.02)
        # backbone
        self.wpe = nn.Embedding(cfg.max_positions, h)
        self.embed_ln = nn.LayerNorm(h)
        self.embed_drop = nn.Dropout(cfg.dropout)
        self.blocks = nn.ModuleList(GptBlock(h, cfg.num_heads, cfg.ffn_mult, cfg.dropout)
                                    for _ in range(cfg.num_layers))
        self.ln_f = nn.LayerNorm(h)
        self.reward_head = nn.Sequential(nn.Linear(h, h // 2), nn.GELU(), nn.Linear(h // 2, h // 4), nn.GELU(),
                                         nn.Linear(h // 4, 1))
        self.direction_head = nn.Sequential(nn.Linear(h, h // 2), nn.GELU(), nn.Linear(h // 2, cfg.dir_dim))
        # the expert's pose action from the last prefix token: an auxiliary target (PrmConfig.lambda_expert) and,
        # with reward_form "estimate", the point the reward measures distance to, on a learned scale tau
        estimate = cfg.reward_form == "estimate"
        self.expert_head = nn.Linear(h, cfg.dir_dim) if cfg.lambda_expert > 0 or estimate else None
        self.estimate_log_tau = nn.Parameter(torch.tensor(math.log(0.1))) if estimate else None
        self.register_buffer("image_mean", torch.tensor(IMAGE_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("image_std", torch.tensor(IMAGE_STD).view(1, 3, 1, 1), persistent=False)
        # GPT-2 init (std 0.02) inside the backbone; the small input/output MLPs keep PyTorch's fan-in init, whose
        # larger scale keeps reward gradients alive at the start (a 0.02-init 3-layer head starts ~constant).
        self.blocks.apply(self._init_weights)
        nn.init.normal_(self.wpe.weight, std=0.02)
        if self.context_embed is not None and self.expert_head is not None:
            # the estimate is a correction to the proposals' mean: start at none, i.e. at consensus's point
            nn.init.zeros_(self.expert_head.weight)
            nn.init.zeros_(self.expert_head.bias)
        if cfg.freeze_vision and self.vision is not None:
            freeze_module(self.vision)
        if cfg.freeze_text:
            freeze_module(self.text)
        self._lowp_weights: dict = {}
        self._text_cache: dict = {}
        self._twin_cache: dict = {}
        self.set_dtype(dtype)
        self.set_score_form(None)
        self.to(device if device is not None else default_device())

    @staticmethod
    def _init_weights(m: nn.Module) -> None:
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, std=0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.Embedding):
            nn.init.normal_(m.weight, std=0.02)

    # ------------------------------------------------------------------ basics
    @property
    def device(self) -> torch.device:
        return self.wpe.weight.device

    def set_score_form(self, form: str | None) -> None:
        """What `score` ranks by: None (as trained: the config's reward_form), "head" (the reward head alone, the
        paper's reward; on an "estimate" model this drops the distance to the expert-pose estimate), or "estimate"
        (the head plus that distance; needs a model trained with reward_form "estimate")."""
        check_score_form(form)
        if form == "estimate" and self.estimate_log_tau is None:
            raise ValueError('score form "estimate" needs a PRM trained with reward_form "estimate"; this one '
                             f'has reward_form {self.config.reward_form!r}')
        self.score_form = form

    def set_dtype(self, dtype: str | torch.dtype) -> None:
        """The default scoring dtype ("auto", "fp32", "bf16" or a torch dtype); bad names raise ValueError now."""
        check_dtype_name(dtype)  # "auto" is resolved per device, on first use (`compute_dtype`)
        self.prm_dtype = dtype
        self._resolved_dtype: dict = {}

    @property
    def compute_dtype(self) -> torch.dtype:
        """`prm_dtype` resolved for the model's device (once per device type)."""
        dev = self.device.type
        if dev not in self._resolved_dtype:
            self._resolved_dtype[dev] = resolve_dtype(self.prm_dtype, self.device)
        return self._resolved_dtype[dev]

    def train(self, mode: bool = True) -> "RoVerPrm":
        super().train(mode)
        # Frozen encoders stay in eval mode (no dropout / statistics drift) while the rest trains.
        for module, frozen in ((self.vision, self.config.freeze_vision), (self.text, self.config.freeze_text),
                               (self.dp_perception, True), (self.locator_perception, True)):
            if module is not None and (frozen or not any(p.requires_grad for p in module.parameters())):
                module.eval()
        return self

    def num_parameters(self, trainable_only: bool = False) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad or not trainable_only)

    def set_vision_encoder(self, encoder: nn.Module | str | Path, freeze: bool = True) -> None:
        """Plug in a vision encoder: a module following `VisionEncoder`'s protocol
        (`forward(images[B,3,S,S]) -> (global[B,D], patches[B,N,D])`, `width == config.vision_width`), or a
        safetensors file with this model's ViT layout (e.g. converted local MAE weights)."""
        if self.vision is None:
            raise ValueError(f'this PRM sees through perception {self.config.perception!r}, not a ViT')
        self._plug_encoder("vision", encoder, self.config.vision_width, "config.vision_width", freeze)
        self.config.freeze_vision = freeze

    def set_text_encoder(self, encoder: nn.Module | str | Path, freeze: bool = True) -> None:
        """Plug in a text encoder: a module with `forward(ids[B,L], eos[B]) -> [B, config.text_embed_dim]` over
        `ByteTokenizer` ids and `width == config.text_embed_dim`, or a safetensors file with this layout."""
        self._plug_encoder("text", encoder, self.config.text_embed_dim, "config.text_embed_dim", freeze)
        self.config.freeze_text = freeze

    def _plug_encoder(self, attr: str, encoder: nn.Module | str | Path, width: int, width_name: str,
                      freeze: bool) -> None:
        if isinstance(encoder, nn.Module):
            if getattr(encoder, "width", None) != width:
                raise ValueError(f"{attr} encoder must expose width == {width_name} ({width}), "
                                 f"got {getattr(encoder, 'width', None)}")
            setattr(self, attr, encoder.to(self.device))
            if freeze:
                freeze_module(getattr(self, attr))
        else:
            load_encoder_weights(getattr(self, attr), encoder, freeze=freeze)
        # A swapped-in module's parameter versions start afresh, so the version sum alone may not change: drop
        # the derived copies (text features, bf16 weights and twin) outright.
        self._lowp_weights, self._text_cache, self._twin_cache = {}, {}, {}

    # ------------------------------------------------------------ validation
    def _check_obs(self, obs: Mapping[str, Any], batched: bool) -> tuple[torch.Tensor, torch.Tensor, list[str]]:
        """Validate an observation (or a batch) -> images [B, 2, S, S, 3] uint8, state [B, 8], instructions."""
        if not isinstance(obs, Mapping):
            raise ValueError(f"observation must be a dict with keys overhead, wrist, state, instruction; "
                             f"got {type(obs).__name__}")
        missing = [k for k in (*CAMERAS, "state", "instruction") if k not in obs]
        if missing:
            raise ValueError(f"observation is missing {missing}; expected keys overhead, wrist, state, instruction")
        s = self.config.image_size
        lead = "[B, " if batched else "["
        images = []
        batch = None
        for cam in CAMERAS:
            img = _as_tensor(obs[cam], cam)
            expected = (s, s, 3)
            shape_ok = img.ndim == (4 if batched else 3) and tuple(img.shape[-3:]) == expected
            if not shape_ok:
                raise ValueError(f"{cam} image must be uint8 {lead}{s}, {s}, 3] (RGB, config.image_size={s}), "
                                 f"got shape {tuple(img.shape)}")
            if img.dtype != torch.uint8:
                raise ValueError(f"{cam} image must be uint8 {lead}{s}, {s}, 3], got dtype {img.dtype}")
            if not batched:
                img = img.unsqueeze(0)
            if batch is None:
                batch = img.shape[0]
            elif img.shape[0] != batch:
                raise ValueError(f"{cam} has batch size {img.shape[0]}, other inputs have {batch}")
            images.append(img)
        state = _as_tensor(obs["state"], "state")
        if not batched:
            state = state.unsqueeze(0) if state.ndim == 1 else state
        if state.ndim != 2 or state.shape != (batch, self.config.state_dim):
            raise ValueError(f"state must have shape {lead}8] (6-D pose + 2-D one-hot gripper), "
                             f"got {tuple(_as_tensor(obs['state'], 'state').shape)}")
        state = state.float()
        if not torch.isfinite(state).all():
            raise ValueError("state contains NaN or inf; expected a finite [x, y, z, roll, pitch, yaw, open, closed]")
        instr = obs["instruction"]
        instructions = [instr] if isinstance(instr, str) else list(instr) if isinstance(instr, (list, tuple)) else None
        if instructions is None or len(instructions) != batch or not all(isinstance(t, str) for t in instructions):
            raise ValueError(f"instruction must be a str (or a list of {batch} str for a batch)")
        dev = self.device
        stacked = torch.stack(images, dim=1).to(dev, non_blocking=True)  # [B, 2, S, S, 3] uint8
        dt = self.wpe.weight.dtype  # fp32, or bf16 for the fast-path twin
        return stacked, state.to(dev, dt), instructions

    # -------------------------------------------------------------- encoders
    @property
    def needs_proposals(self) -> bool:
        """Whether scoring needs the tick's proposals (`condition`): PrmConfig.proposal_context."""
        return self.context_embed is not None

    def _context(self, proposals: Any, batch: int | None) -> torch.Tensor | None:
        """proposals [B, N, 7] (or [N, 7] with batch None) -> summaries [B, 12]; None where the PRM takes none."""
        if self.context_embed is None:
            return None
        if proposals is None:
            raise ValueError("this PRM conditions on the base policy's proposals (PrmConfig.proposal_context): "
                             "pass proposals [B, N, 7] (forward) or condition(cache, proposals [N, 7]) (scoring)")
        p = _as_tensor(proposals, "proposals")
        shape = tuple(p.shape)
        p = p.unsqueeze(0) if batch is None and p.ndim == 2 else p
        b = 1 if batch is None else batch
        if p.ndim != 3 or p.shape[0] != b or p.shape[1] < 1 or p.shape[2] != self.config.action_dim:
            want = "[N >= 1, 7]" if batch is None else f"[{b}, N >= 1, 7] (one row per observation)"
            raise ValueError(f"proposals must have shape {want}, got {shape}")
        if not p.is_floating_point() or not torch.isfinite(p).all():
            raise ValueError("proposals must be finite floats; pass the finite proposals RoVer scores")
        return proposal_summary(p.to(self.device))

    def encode_observation(self, obs: Mapping[str, Any], batched: bool = True,
                           context: torch.Tensor | None = None) -> torch.Tensor:
        """Observation tokens entering the transformer, positions added: [B, P, H]; with `context` (summaries
        [B, 12], `proposal_summary`) the proposals' token ends them."""
        images, state, instructions = self._check_obs(obs, batched)
        b = images.shape[0]
        cams = len(CAMERAS)
        text = self._encode_text(instructions)
        relative = not self.config.locator_absolute  # only with perception "locator" (PrmConfig.validate)
        seen_state = state
        if relative:
            seen_state = state.clone()
            seen_state[:, :2] = 0  # the tool's table x, y
        tokens = [self.text_proj(text).unsqueeze(1), self.state_embed(seen_state).unsqueeze(1)]
        if self.locator_perception is not None:
            geometry, pooled, est = (t.to(state.dtype) for t in self.locator_perception(images, instructions, state))
            if relative:
                geometry = geometry.clone()
                geometry[:, :self.locator_perception.absolute_dim] = 0  # the keypoints' table x, y
            lt = self.locator_tokens
            tokens += [lt["geometry"](geometry).unsqueeze(1), lt["object"](pooled[:, 0]).unsqueeze(1),
                       lt["place"](pooled[:, 1]).unsqueeze(1), lt["estimates"](est).unsqueeze(1)]
        elif self.dp_perception is not None:
            feats = self.dp_perception(images, instructions).to(state.dtype)  # [B, cams, F], frozen
            tokens += [self.camera_feature[cam](feats[:, i]).unsqueeze(1) for i, cam in enumerate(CAMERAS)]
        else:
            x = images.permute(0, 1, 4, 2, 3).float().div_(255.0)
            x = ((x - self.image_mean.unsqueeze(0)) / self.image_std.unsqueeze(0)).to(state.dtype)
            flat = x.reshape(b * cams, *x.shape[2:])
            with torch.set_grad_enabled(torch.is_grad_enabled()
                                        and any(p.requires_grad for p in self.vision.parameters())):
                glob, patches = self.vision(flat)
            latents = self.resampler(patches)
            glob = glob.view(b, cams, -1)
            latents = latents.view(b, cams, latents.shape[1], -1)
            for i, cam in enumerate(CAMERAS):
                tokens.append(self.camera_global[cam](glob[:, i]).unsqueeze(1))
                tokens.append(self.camera_latents[cam](latents[:, i]))
        if context is not None:
            tokens.append(self.context_embed(context.to(state.dtype)).unsqueeze(1))
        x = torch.cat(tokens, dim=1)
        p = x.shape[1]
        return self.embed_drop(self.embed_ln(x + self.wpe.weight[:p]))

    def _encode_text(self, instructions: list[str]) -> torch.Tensor:
        """Text features [B, text_embed_dim]. At inference the instruction of an episode repeats every tick, so
        its feature is kept per (instruction, weights version, autocast dtype): exact, as the encoder is
        deterministic in eval mode."""
        grad = torch.is_grad_enabled() and any(p.requires_grad for p in self.text.parameters())
        use_cache = not grad and not self.text.training and len(instructions) == 1
        key = None
        if use_cache:
            lowp = torch.get_autocast_dtype(self.device.type) if torch.is_autocast_enabled(self.device.type) else None
            key = (instructions[0], self._weights_version(), lowp)
            hit = self._text_cache.get(key)
            if hit is not None:
                return hit
        ids, eos = self.tokenizer(instructions)
        # Always the full padded length, although the causal encoder's EOS feature ignores the padding: cutting at
        # the last EOS gave every instruction length its own tensor shapes, and the CPU kernels' per-shape caches
        # then grew with each new instruction (resident memory rose per episode in `rover-drake soak`).
        with torch.set_grad_enabled(grad):
            text = self.text(ids.to(self.device), eos.to(self.device))
        if use_cache:
            if len(self._text_cache) >= 64:
                self._text_cache.clear()
            self._text_cache[key] = text
        return text

    def action_encode(self, actions: torch.Tensor) -> torch.Tensor:
        """Per-candidate action token (embedding + Action Amplifier): [..., 7] -> [..., H]."""
        return self.amplifier(self.action_embed(actions))

    def _suffix_embeds(self, action_tokens: torch.Tensor) -> torch.Tensor:
        """[..., H] action tokens -> [..., 3, H] (action, reward query, direction query), positions added."""
        p = self.config.prefix_len
        queries = torch.stack([self.reward_query, self.direction_query]).expand(*action_tokens.shape[:-1], 2, -1)
        x = torch.cat([action_tokens.unsqueeze(-2), queries], dim=-2)
        return self.embed_drop(self.embed_ln(x + self.wpe.weight[p:p + 3]))

    def _heads(self, h_reward: torch.Tensor, h_dir: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        reward = self.reward_head(h_reward).squeeze(-1)
        direction = F.normalize(self.direction_head(h_dir).float(), dim=-1, eps=1e-12)
        return reward.float(), direction

    def _expert(self, h_prefix_last: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        """The auxiliary expert-pose estimate from the last prefix token's final hidden state: [N, H] -> [N, 6];
        with proposal context, a correction to the proposals' mean (context [N, 12])."""
        if self.expert_head is None:
            raise ValueError("this PRM has no expert head: it was built with PrmConfig.lambda_expert = 0 and "
                             'reward_form "head"')
        out = self.expert_head(self.ln_f(h_prefix_last)).float()
        return out if context is None else out + context[:, :POSE_DIM].float()

    def _estimate_direction(self, pose: torch.Tensor, expert: torch.Tensor, head: torch.Tensor) -> torch.Tensor:
        """direction_form "estimate": the unit way from candidate poses [..., 6] to the estimates e [..., 6]; the
        head's direction `head` [..., 6] where the two coincide (no way to point)."""
        way = expert.float() - pose.float()
        norm = way.norm(dim=-1, keepdim=True)
        return torch.where(norm > 1e-6, way / norm.clamp_min(1e-6), head.float())

    def _estimate_reward(self, pose: torch.Tensor, expert: torch.Tensor) -> torch.Tensor:
        """reward_form "estimate": -|pose - e|^2 / (2 tau^2) for candidate poses [..., 6] and estimates e [..., 6]."""
        tau2 = (2.0 * self.estimate_log_tau).exp()
        return -(pose.float() - expert.float()).pow(2).sum(-1) / (2.0 * tau2)

    def _transformer(self, prefix: torch.Tensor, suffix: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Full causal transformer over [prefix; suffix] sequences: prefix [N, P, H], suffix [N, 3, H] ->
        (rewards [N], directions [N, 6], the last prefix token's final hidden state [N, H])."""
        x = torch.cat([prefix, suffix], dim=1)
        for block in self.blocks:
            x = block(x)
        h_last = x[:, prefix.shape[1] - 1]
        x = self.ln_f(x[:, -2:])
        return (*self._heads(x[:, 0], x[:, 1]), h_last)

    # --------------------------------------------------------------- forward
    def forward(self, obs_batch: Mapping[str, Any], actions: Any, share_prefix: bool = False,
                return_expert: bool = False, proposals: Any = None) -> tuple[torch.Tensor, ...]:
        """Uncached forward for training: obs batch of B, actions [B, K, 7] -> rewards [B, K], dirs [B, K, 6]
        (and, with `return_expert`, the expert head's pose estimate [B, 6]; the head exists where
        PrmConfig.lambda_expert > 0 or reward_form is "estimate").

        Default: every (observation, candidate) pair runs its whole sequence through the transformer.
        `share_prefix=True` runs each observation's prefix once and its K suffixes against it (the same function,
        differentiable, ~(P + 3K) / (25K) of the cost; dropout masks in the prefix are then shared by the K).
        `proposals` [B, N, 7]: each observation's base-policy proposals, for a PRM with proposal context.
        """
        a = _as_tensor(actions, "actions")
        context = self._context(proposals, a.shape[0]) if a.ndim == 3 else None  # else validate_actions raises
        prefix = self.encode_observation(obs_batch, batched=True, context=context)
        b = prefix.shape[0]
        a = validate_actions(actions, batch_shape=(b,)).to(self.device)
        k = a.shape[1]
        suffix = self._suffix_embeds(self.action_encode(a))  # [B, K, 3, H]
        estimate = self.estimate_log_tau is not None
        need_expert = return_expert or estimate or self.config.direction_form == "estimate"
        if share_prefix:
            reward, direction, h_last = self._transformer_shared(prefix, suffix.reshape(b * k, 3, -1), k,
                                                                 full_prefix=need_expert)
        else:
            prefix = prefix.unsqueeze(1).expand(b, k, *prefix.shape[1:]).reshape(b * k, *prefix.shape[1:])
            reward, direction, h_last = self._transformer(prefix, suffix.reshape(b * k, 3, -1))
            h_last = h_last.view(b, k, -1)[:, 0]  # causal: the same for an observation's K sequences
        reward, direction = reward.view(b, k), direction.view(b, k, -1)
        expert = self._expert(h_last, context) if need_expert else None
        if estimate:
            reward = reward + self._estimate_reward(a[..., :POSE_DIM], expert[:, None])
        if self.config.direction_form == "estimate":
            direction = self._estimate_direction(a[..., :POSE_DIM], expert[:, None], direction)
        out = (reward, direction)
        return (*out, expert) if return_expert else out

    def _transformer_shared(self, prefix: torch.Tensor, suffix: torch.Tensor, k: int,
                            full_prefix: bool = False) -> tuple[torch.Tensor, ...]:
        """prefix [B, P, H] once, suffix [B*K, 3, H] attending to its observation's prefix keys/values ->
        (rewards, directions, the last prefix token's final hidden state [B, H], or None unless `full_prefix`)."""
        p = prefix.shape[1]
        mask = torch.ones(3, p + 3, dtype=torch.bool, device=prefix.device)
        mask[:, p:] = torch.ones(3, 3, dtype=torch.bool, device=prefix.device).tril()
        xp, xs = prefix, suffix
        for i, block in enumerate(self.blocks):
            qp, kp, vp = block.qkv(xp)
            qs, ks, vs = block.qkv(xs)
            kp_k = kp.repeat_interleave(k, dim=0)
            vp_k = vp.repeat_interleave(k, dim=0)
            drop = block.dropout if self.training else 0.0
            att_s = F.scaled_dot_product_attention(qs, torch.cat([kp_k, ks], 2), torch.cat([vp_k, vs], 2),
                                                   attn_mask=mask, dropout_p=drop)
            xs = block.finish(xs, att_s)
            if full_prefix or i < len(self.blocks) - 1:  # the last layer's prefix output feeds only the expert head
                xp = block.finish(xp, F.scaled_dot_product_attention(qp, kp, vp, is_causal=True, dropout_p=drop))
        xs = self.ln_f(xs[:, -2:])
        return (*self._heads(xs[:, 0], xs[:, 1]), xp[:, -1] if full_prefix else None)

    # ------------------------------------------------------- perception cache
    def _weights_version(self) -> int:
        return sum(p._version for p in self.parameters())

    @torch.inference_mode()
    def pre_encode(self, obs: Mapping[str, Any], dtype: str | torch.dtype | None = None,
                   proposals: Any = None) -> PerceptionCache:
        """Encode one observation (unbatched dict) once per control tick; see `PerceptionCache`.

        `dtype=torch.bfloat16` runs the encoders and the prefix in a bf16 copy of the model (the fast path, paired
        with `score(..., dtype=torch.bfloat16)`); fp32 is exact. None: the model's `compute_dtype`.
        `proposals` [N, 7]: condition at once (`condition`); a PRM with proposal context needs it before `score`."""
        dtype = self.compute_dtype if dtype is None else resolve_dtype(dtype, self.device)
        src = self if dtype == torch.float32 else lowp_twin(self, dtype)
        was_training = self.training
        self.eval()
        try:
            x = src.encode_observation(obs, batched=False)  # [1, P, H]: the observation's tokens
            qs = self._suffix_embeds(torch.zeros(1, self.config.hidden_size, device=self.device))[0, 1:]
            b0 = self.blocks[0]
            qkv0 = b0.c_attn(b0.ln_1(qs))
            cache = self._prefix_cache(src, x, qkv0, dtype)
        finally:
            self.train(was_training)
        return cache if proposals is None else self.condition(cache, proposals)

    def _prefix_cache(self, src: "RoVerPrm", x: torch.Tensor, qkv0: torch.Tensor, dtype: torch.dtype) -> PerceptionCache:
        """The observation's prefix embeddings x [1, P, H] through every layer of `src` (self or its low-precision
        twin). A PRM with proposal context gets its expert estimate from `condition`, which reads their token."""
        prefix = x[0].clone()
        keys, values = [], []
        for block in src.blocks:
            q, k, v = block.qkv(x)
            keys.append(k[0])
            values.append(v[0])
            x = block.finish(x, F.scaled_dot_product_attention(q, k, v, is_causal=True))
        expert = src._expert(x[:, -1])[0].float() if src.expert_head is not None and not self.needs_proposals else None
        return PerceptionCache(prefix.float(), torch.stack(keys).float(), torch.stack(values).float(), qkv0.float(),
                               self._weights_version(), expert, dtype=dtype)

    @torch.inference_mode()
    def condition(self, cache: PerceptionCache, proposals: Any) -> PerceptionCache:
        """`pre_encode`'s cache with this tick's N proposals [N, 7] in the prefix (PrmConfig.proposal_context):
        their summary token runs through the layers against the cached keys and values (causal, so the
        observation's tokens are unchanged) and joins them. A PRM without proposal context returns the cache as it
        is."""
        if self.context_embed is None:
            return cache
        self._check_cache(cache)
        if cache.context is not None:
            raise ValueError("this PerceptionCache is conditioned on proposals already; condition pre_encode's cache")
        context = self._context(proposals, None)
        dt = cache.dtype
        src = self if dt == torch.float32 else lowp_twin(self, dt)
        was_training = self.training
        self.eval()
        try:
            tok = src.embed_ln(src.context_embed(context.to(dt)) + src.wpe.weight[self.config.observation_len])
            x = tok[None]  # [1, 1, H]
            keys, values = [], []
            for li, block in enumerate(src.blocks):
                q, k, v = block.qkv(x)
                keys.append(k[0])
                values.append(v[0])
                k_all = torch.cat([cache.keys[li].to(dt), k[0]], dim=1)[None]
                v_all = torch.cat([cache.values[li].to(dt), v[0]], dim=1)[None]
                x = block.finish(x, F.scaled_dot_product_attention(q, k_all, v_all))
            expert = src._expert(x[:, -1], context)[0].float() if src.expert_head is not None else None
        finally:
            self.train(was_training)
        return PerceptionCache(torch.cat([cache.prefix_embeds, tok.float()]),
                               torch.cat([cache.keys, torch.stack(keys).float()], dim=2),
                               torch.cat([cache.values, torch.stack(values).float()], dim=2), cache.query_qkv0,
                               cache.weights_version, expert, context[0].float(), dt)

    def _check_cache(self, cache: PerceptionCache) -> None:
        if not isinstance(cache, PerceptionCache):
            raise ValueError(f"score needs a PerceptionCache from pre_encode(obs), got {type(cache).__name__}")
        if cache.weights_version != self._weights_version():
            raise ValueError("this PerceptionCache was made before the weights changed; call pre_encode again")
        if cache.keys.shape[2] != (self.config.prefix_len if cache.context is not None else
                                   self.config.observation_len):
            raise ValueError(f"this PerceptionCache has {cache.keys.shape[2]} prefix tokens; this PRM's prefix has "
                             f"{self.config.prefix_len} (was it made by another PRM?)")

    @torch.inference_mode()
    def score(self, cache: PerceptionCache, actions: Any, chunk_size: int = 512,
              dtype: str | torch.dtype | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Score K candidates against one cached observation: -> rewards [K], unit directions [K, 6].

        Only the action token and the two query tokens run through the layers, all K at once (in chunks of
        `chunk_size`). Eval semantics (no dropout). `dtype=torch.bfloat16` is the fast path on CPUs with
        AVX-512-BF16 / AMX and on GPUs; fp32 matches `forward` to < 1e-5. None: the model's `compute_dtype`.
        """
        self._check_cache(cache)
        if self.context_embed is not None and cache.context is None:
            raise ValueError("this PRM conditions on the base policy's proposals (PrmConfig.proposal_context): "
                             "score condition(cache, proposals [N, 7]) instead of pre_encode's cache")
        a = validate_actions(actions).to(self.device)
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
        dtype = self.compute_dtype if dtype is None else resolve_dtype(dtype, self.device)
        fp32 = dtype == torch.float32
        weights = suffix_weights(self, dtype, prescale_q=fp32)
        suffix = score_suffix_fp32 if fp32 else score_suffix
        # bf16: matmuls and attention in bf16, the residual stream and LayerNorms in fp32
        keys, values, qkv0 = cache.as_dtype(dtype)
        rewards, dirs = [], []
        p = self.config.prefix_len
        pos_a = self.wpe.weight[p]
        for start in range(0, a.shape[0], chunk_size):
            tok = self.amplifier(self.action_embed(a[start:start + chunk_size]))
            tok = self.embed_ln(tok + pos_a)
            hid = suffix(self, tok, weights, keys, values, qkv0)
            hid = F.layer_norm(hid, (hid.shape[-1],), self.ln_f.weight, self.ln_f.bias, self.ln_f.eps)
            r, d = self._heads(hid[:, 0], hid[:, 1])
            rewards.append(r)
            dirs.append(d)
        rewards, dirs = torch.cat(rewards), torch.cat(dirs)
        if self.estimate_log_tau is not None and self.score_form != "head":
            rewards = rewards + self._estimate_reward(a[:, :POSE_DIM], cache.expert)
        if self.config.direction_form == "estimate":
            dirs = self._estimate_direction(a[:, :POSE_DIM], cache.expert, dirs)
        if not (torch.isfinite(rewards).all() and torch.isfinite(dirs).all()):
            # a NaN score would make the selector's argmax arbitrary: never let it reach the robot
            raise FloatingPointError("PRM produced NaN/inf scores; the weights or the cached observation are bad")
        return rewards, dirs

    def _query_embeds(self, dtype: torch.dtype) -> torch.Tensor:
        """The two query tokens as they enter layer 0 (candidate-independent): [2, H]."""
        p = self.config.prefix_len
        q = torch.stack([self.reward_query, self.direction_query]) + self.wpe.weight[p + 1:p + 3]
        return self.embed_ln(q).to(dtype)

    # ------------------------------------------------------------- save/load
    def save_pretrained(self, folder: str | Path) -> Path:
        """Write `config.json` + `model.safetensors` into `folder` (atomically)."""
        folder = Path(folder)
        with atomic_folder(folder) as tmp:
            self.config.save(tmp / CONFIG_NAME)
            save_tensors(self.state_dict(), tmp / WEIGHTS_NAME, metadata={"format": "pt", "model": "RoVerPrm"})
        return folder

    @classmethod
    def from_pretrained(cls, folder: str | Path, device: str | torch.device | None = None,
                        dtype: str | torch.dtype = "auto") -> "RoVerPrm":
        """Load a checkpoint folder; mismatched config/weights or a corrupt file raise a clear error.
        `dtype`: the default scoring dtype (see `__init__`)."""
        model = load_weights_folder(folder, PrmConfig, lambda c: cls(c, device="cpu", dtype=dtype), "PRM")
        return model.to(device if device is not None else default_device())
