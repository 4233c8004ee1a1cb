"""The Diffusion Policy network (`DiffusionModel`): observation encoders, a 1-D conditional U-Net, and the
diffusers schedulers for training (DDPM) and sampling (DDIM).

Shape names used in the comments:
    B  batch (training samples, or N proposals at inference)
    To n_obs_steps (observations conditioned on, oldest first)
    Tp horizon (actions denoised together)
    Ta n_action_steps (actions returned; the slice [To-1, To-1+Ta) of the horizon)
    Da action dim (7), Ds state dim (8), Fs state features (11)
    S  encoder image side (config.image_size), C channels, K spatial-softmax keypoints
    G  global conditioning width = To * (cameras * image_feature_dim + Fs) + text_embed_dim

Written for this project from the architecture description of Chi et al. (CNN-based Diffusion Policy).
"""

from __future__ import annotations

import math
import re
import zlib
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rover_drake.checkpoints import CONFIG_NAME, WEIGHTS_NAME, atomic_folder, load_weights_folder, save_tensors
from rover_drake.layers import ByteTokenizer, EncoderBlock

from rover_drake.interfaces import ACTION_DIM, CAMERAS, STATE_DIM

from . import time_major
from .configuration_diffusion import CAMERA_SIZE, STATE_FEATURE_DIM, DiffusionConfig


def default_device() -> torch.device:
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


# ----------------------------------------------------------------------------- image preprocessing
def resize_images(images: np.ndarray | torch.Tensor, size: int) -> torch.Tensor:
    """uint8 `[..., H, W, 3]` -> uint8 `[..., size, size, 3]` by area averaging (a no-op at H = W = size).

    The same function prepares training data and inference inputs, so both see identical pixels.
    """
    x = torch.as_tensor(images)
    if x.shape[-3] == size and x.shape[-2] == size:
        return x
    lead = x.shape[:-3]
    flat = x.reshape(-1, *x.shape[-3:]).permute(0, 3, 1, 2).float()  # [M, 3, H, W]
    out = F.interpolate(flat, size=(size, size), mode="area")
    out = out.round_().clamp_(0, 255).to(torch.uint8).permute(0, 2, 3, 1)
    return out.reshape(*lead, size, size, 3).contiguous()


def prepare_images(images: np.ndarray | torch.Tensor, camera: str, config: DiffusionConfig) -> torch.Tensor:
    """One camera's uint8 `[..., H, W, 3]` frames -> the encoder's `[..., S, S, 3]`: the overhead crop
    (`config.overhead_crop`, in the native frame) and then `resize_images`. Training data, inference inputs and the
    PRM's DP perception all go through here."""
    x = torch.as_tensor(images)
    if camera == "overhead" and config.overhead_crop is not None:
        if x.shape[-3] != CAMERA_SIZE or x.shape[-2] != CAMERA_SIZE:
            raise ValueError(f"overhead_crop={list(config.overhead_crop)} is in pixels of the native "
                             f"{CAMERA_SIZE}x{CAMERA_SIZE} overhead image; got frames of {tuple(x.shape[-3:-1])}")
        row, col, side = config.overhead_crop
        x = x[..., row:row + side, col:col + side, :]
    return resize_images(x, config.image_size)


def state_features(state: torch.Tensor) -> torch.Tensor:
    """`[..., 8]` state -> `[..., 11]`: xyz, sin(rpy), cos(rpy), one-hot gripper (continuous across +-pi)."""
    rpy = state[..., 3:6]
    return torch.cat([state[..., :3], torch.sin(rpy), torch.cos(rpy), state[..., 6:8]], dim=-1)


def random_shift(images: torch.Tensor, pad: int, generator: torch.Generator, group: int = 1) -> torch.Tensor:
    """Pad `[M, C, S, S]` by `pad` (replicate) and crop back at a random offset (DrQ-style shift), one offset per
    `group` consecutive images: the To frames of one window share it, so the shift cannot hide the motion between
    them (at 64 px one overhead pixel is about 2 cm, one tick's travel)."""
    if pad <= 0:
        return images
    m, _, s, _ = images.shape
    if group < 1 or m % group:
        raise ValueError(f"random_shift: {m} images do not split into groups of {group}")
    padded = F.pad(images, (pad, pad, pad, pad), mode="replicate")
    off = torch.randint(0, 2 * pad + 1, (m // group, 2), generator=generator, device=generator.device)
    off = off.to(images.device).repeat_interleave(group, dim=0)
    ar = torch.arange(s, device=images.device)
    rows = (off[:, 0:1] + ar)[:, None, :, None].expand(m, images.shape[1], s, s + 2 * pad)
    shifted = padded.gather(2, rows)  # [M, C, S, S+2p]
    cols = (off[:, 1:2] + ar)[:, None, None, :].expand(m, images.shape[1], s, s)
    return shifted.gather(3, cols)


# ----------------------------------------------------------------------------- vision
class BasicBlock(nn.Module):
    """ResNet BasicBlock (two 3x3 convs + identity or 1x1 projection), GroupNorm in place of BatchNorm."""

    def __init__(self, c_in: int, c_out: int, stride: int, groups: int):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.norm1 = nn.GroupNorm(groups, c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.norm2 = nn.GroupNorm(groups, c_out)
        self.down = None
        if stride != 1 or c_in != c_out:
            self.down = nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.GroupNorm(groups, c_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.norm1(self.conv1(x)))
        y = self.norm2(self.conv2(y))
        return F.relu(y + (x if self.down is None else self.down(x)))


class SpatialSoftmax(nn.Module):
    """`[M, C, h, w]` -> `[M, 2K]`: a 1x1 conv to K maps, softmax over pixels, expected (x, y) in [-1, 1] each."""

    def __init__(self, channels: int, keypoints: int, side: int):
        super().__init__()
        self.proj = nn.Conv2d(channels, keypoints, 1)
        lin = torch.linspace(-1.0, 1.0, side) if side > 1 else torch.zeros(1)
        gy, gx = torch.meshgrid(lin, lin, indexing="ij")
        self.register_buffer("grid", torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=1), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        attn = torch.softmax(self.proj(x).flatten(2), dim=-1)  # [M, K, h*w]
        return (attn @ self.grid).flatten(1)  # [M, K, 2] -> [M, 2K]


class StageFilm(nn.Module):
    """Instruction FiLM of one encoder stage: `h [M, C, h, w]`, `text [M, Dt]` -> `h * (1 + gamma) + beta`.

    The linear starts at zero, so a new FiLM is the identity and can be added to trained encoders."""

    def __init__(self, text_dim: int, channels: int):
        super().__init__()
        self.linear = nn.Linear(text_dim, 2 * channels)
        nn.init.zeros_(self.linear.weight)
        nn.init.zeros_(self.linear.bias)

    def forward(self, h: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        gamma, beta = self.linear(text)[:, :, None, None].chunk(2, dim=1)  # each [M, C, 1, 1]
        return h * (1.0 + gamma) + beta


class ResNet18Encoder(nn.Module):
    """ResNet-18 topology (stem, BasicBlocks [2, 2, 2, 2] at widths w, 2w, 4w, 8w), GroupNorm, spatial-softmax
    keypoints and a linear: uint8-derived float images `[M, 3, S, S]` in [-1, 1] -> `[M, image_feature_dim]`.

    With `config.image_film` each of the four stages is FiLM-modulated by the instruction feature `[M, Dt]`."""

    def __init__(self, config: DiffusionConfig):
        super().__init__()
        w, g = config.encoder_width, config.encoder_groups
        self.stem = nn.Sequential(nn.Conv2d(3, w, 7, 2, 3, bias=False), nn.GroupNorm(g, w), nn.ReLU(inplace=True))
        self.pool = nn.MaxPool2d(3, 2, 1) if config.encoder_stem_pool else nn.Identity()
        widths = [w, 2 * w, 4 * w, 8 * w]
        layers, c_in = [], w
        for i, c in enumerate(widths):
            stride = 1 if i == 0 else 2
            layers += [BasicBlock(c_in, c, stride, g), BasicBlock(c, c, 1, g)]
            c_in = c
        self.layers = nn.Sequential(*layers)  # flat, two blocks per stage (the tensor names of earlier checkpoints)
        self.film = (nn.ModuleList(StageFilm(config.text_embed_dim, c) for c in widths) if config.image_film
                     else None)
        self.keypoints = SpatialSoftmax(8 * w, config.spatial_keypoints, config.feature_map_side)
        self.out = nn.Linear(2 * config.spatial_keypoints, config.image_feature_dim)

    def forward(self, x: torch.Tensor, text: torch.Tensor | None = None) -> torch.Tensor:
        h = self.pool(self.stem(x))
        if self.film is None:
            h = self.layers(h)
        else:
            if text is None or text.shape[0] != x.shape[0]:
                raise ValueError(f"this encoder is FiLM-conditioned: it needs one instruction feature per image "
                                 f"([{x.shape[0]}, text_embed_dim]), got "
                                 f"{None if text is None else tuple(text.shape)}")
            for stage, film in enumerate(self.film):
                h = film(self.layers[2 * stage + 1](self.layers[2 * stage](h)), text)
        return self.out(self.keypoints(h))


# ----------------------------------------------------------------------------- text
class ByteInstructionEncoder(nn.Module):
    """Byte tokens -> embedding + position -> 1-D conv + GELU -> masked mean -> linear: `[B, text_embed_dim]`."""

    def __init__(self, config: DiffusionConfig):
        super().__init__()
        d = config.text_embed_dim
        self.tokenizer = ByteTokenizer(config.text_max_len)
        self.embedding = nn.Embedding(ByteTokenizer.vocab_size, d)
        self.position = nn.Parameter(torch.randn(config.text_max_len, d) * 0.02)
        self.conv = nn.Conv1d(d, d, config.text_kernel_size, padding=config.text_kernel_size // 2)
        self.out = nn.Linear(d, d)

    def forward(self, instructions: Sequence[str]) -> torch.Tensor:
        ids, _ = self.tokenizer(list(instructions))
        ids = ids.to(self.position.device)
        mask = (ids != ByteTokenizer.PAD).float()[:, :, None]  # [B, L, 1]
        x = (self.embedding(ids) + self.position[: ids.shape[1]]) * mask
        x = F.gelu(self.conv(x.transpose(1, 2))).transpose(1, 2)  # [B, L, D]
        return self.out((x * mask).sum(1) / mask.sum(1).clamp(min=1.0))


def word_ids(instructions: Sequence[str], buckets: int, max_words: int) -> torch.Tensor:
    """`[B, 1 + max_words]` int64: [CLS] (= buckets + 1), then each lower-case word's crc32 bucket in 1..buckets,
    then 0 (padding). crc32, not Python's salted hash(), so ids are the same in every process."""
    rows = torch.zeros(len(instructions), 1 + max_words, dtype=torch.long)
    rows[:, 0] = buckets + 1
    for i, text in enumerate(instructions):
        if not isinstance(text, str):
            raise ValueError(f"instruction must be a str, got {type(text).__name__}")
        words = re.findall(r"[a-z0-9]+", text.lower())[:max_words]
        if words:
            rows[i, 1:1 + len(words)] = torch.tensor([zlib.crc32(w.encode()) % buckets + 1 for w in words])
    return rows


class WordInstructionEncoder(nn.Module):
    """Hashed words + position -> `text_layers` transformer blocks -> the [CLS] token -> linear:
    `[B, text_embed_dim]`."""

    def __init__(self, config: DiffusionConfig):
        super().__init__()
        w = config.text_width
        self.buckets, self.max_words = config.text_word_buckets, config.text_max_words
        self.embedding = nn.Embedding(config.text_word_buckets + 2, w, padding_idx=0)
        self.position = nn.Parameter(torch.randn(1 + config.text_max_words, w) * 0.02)
        self.blocks = nn.ModuleList(EncoderBlock(w, config.text_heads, mlp_ratio=2) for _ in range(config.text_layers))
        self.ln = nn.LayerNorm(w)
        self.out = nn.Linear(w, config.text_embed_dim)

    def forward(self, instructions: Sequence[str]) -> torch.Tensor:
        ids = word_ids(list(instructions), self.buckets, self.max_words).to(self.position.device)
        keep = ids != 0  # the [CLS] is always kept, so no row is all padding
        x = self.embedding(ids) + self.position
        for block in self.blocks:
            x = block(x, keep)
        return self.out(self.ln(x[:, 0]))


def InstructionEncoder(config: DiffusionConfig) -> nn.Module:
    """The instruction encoder `config.text_encoder` names."""
    return WordInstructionEncoder(config) if config.text_encoder == "words" else ByteInstructionEncoder(config)


# ----------------------------------------------------------------------------- 1-D conditional U-Net
class SinusoidalStepEmbedding(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:  # [B] -> [B, dim]
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device, dtype=torch.float32) / (half - 1))
        args = t.float()[:, None] * freqs[None]
        return torch.cat([args.sin(), args.cos()], dim=-1)


class Conv1dBlock(nn.Sequential):
    """Conv1d -> GroupNorm -> Mish, length preserving."""

    def __init__(self, c_in: int, c_out: int, kernel: int, groups: int):
        super().__init__(nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2), nn.GroupNorm(groups, c_out), nn.Mish())

    def forward_time_major(self, h: torch.Tensor) -> torch.Tensor:  # [B, T, Cin] -> [B, T, Cout]
        return F.mish(time_major.group_norm(self[1], time_major.conv1d(self[0], h)))


class ConditionalResBlock1D(nn.Module):
    """Two conv blocks with FiLM between them: `x [B, Cin, T]`, `cond [B, Dc]` -> `[B, Cout, T]`.

    FiLM: cond -> Mish -> Linear -> per-channel (scale, bias), `h = scale * h + bias` after the first conv block.
    """

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int, groups: int):
        super().__init__()
        self.block1 = Conv1dBlock(c_in, c_out, kernel, groups)
        self.block2 = Conv1dBlock(c_out, c_out, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.block1(x)
        scale, bias = self.film(cond)[:, :, None].chunk(2, dim=1)  # each [B, Cout, 1]
        h = self.block2(scale * h + bias)
        return h + self.residual(x)

    def forward_time_major(self, x: torch.Tensor, scale: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """`forward` in time-major layout: `x [B, T, Cin]` and this block's FiLM terms `[B or 1, 1, Cout]`
        (`ConditionalUnet1D.film_terms`) -> `[B, T, Cout]`."""
        h = self.block1.forward_time_major(x)
        h = self.block2.forward_time_major(torch.addcmul(bias, scale, h))
        return h + (x if isinstance(self.residual, nn.Identity) else time_major.conv1d(self.residual, x))


class ConditionalUnet1D(nn.Module):
    """`noisy actions [B, Tp, Da]`, `timesteps [B]`, `global_cond [B, G]` -> predicted noise `[B, Tp, Da]`.

    Levels `down_dims`; each but the last halves the time axis (stride-2 conv), the decoder mirrors it with
    transposed convs and skip connections; every residual block is FiLM-conditioned on [step embedding, G].
    """

    def __init__(self, config: DiffusionConfig, input_dim: int = ACTION_DIM):
        super().__init__()
        dsed, k, g = config.diffusion_step_embed_dim, config.kernel_size, config.n_groups
        self.step_embed = nn.Sequential(SinusoidalStepEmbedding(dsed), nn.Linear(dsed, 4 * dsed), nn.Mish(),
                                        nn.Linear(4 * dsed, dsed))
        cond_dim = dsed + config.global_cond_dim
        dims = [input_dim, *config.down_dims]
        pairs = list(zip(dims[:-1], dims[1:]))
        self.down = nn.ModuleList()
        for i, (ci, co) in enumerate(pairs):
            last = i == len(pairs) - 1
            self.down.append(nn.ModuleList([
                ConditionalResBlock1D(ci, co, cond_dim, k, g), ConditionalResBlock1D(co, co, cond_dim, k, g),
                nn.Conv1d(co, co, 3, 2, 1) if not last else nn.Identity()]))
        mid = config.down_dims[-1]
        self.mid = nn.ModuleList([ConditionalResBlock1D(mid, mid, cond_dim, k, g) for _ in range(2)])
        self.up = nn.ModuleList()
        # One decoder level per halving: it takes the matching encoder level's skip, then doubles the length.
        for ci, co in reversed(pairs[1:]):
            self.up.append(nn.ModuleList([
                ConditionalResBlock1D(2 * co, ci, cond_dim, k, g), ConditionalResBlock1D(ci, ci, cond_dim, k, g),
                nn.ConvTranspose1d(ci, ci, 4, 2, 1)]))
        start = config.down_dims[0]
        self.final = nn.Sequential(Conv1dBlock(start, start, k, g), nn.Conv1d(start, input_dim, 1))

    def forward(self, x: torch.Tensor, timesteps: torch.Tensor, global_cond: torch.Tensor) -> torch.Tensor:
        cond = torch.cat([self.step_embed(timesteps), global_cond], dim=-1)  # [B, dsed + G]
        h = x.transpose(1, 2)  # [B, Da, Tp]
        skips = []
        for res1, res2, down in self.down:
            h = res2(res1(h, cond), cond)
            skips.append(h)
            h = down(h)
        for res in self.mid:
            h = res(h, cond)
        for res1, res2, up in self.up:
            h = torch.cat([h, skips.pop()], dim=1)
            h = up(res2(res1(h, cond), cond))
        return self.final(h).transpose(1, 2)  # [B, Tp, Da]

    def res_blocks(self) -> list[ConditionalResBlock1D]:
        """The residual blocks in the order `forward` runs them."""
        return [b for level in (*self.down, self.mid, *self.up) for b in level
                if isinstance(b, ConditionalResBlock1D)]

    def film_terms(self, timesteps: torch.Tensor, global_cond: torch.Tensor) -> list[tuple[torch.Tensor, ...]]:
        """Every residual block's FiLM (scale, bias), each `[R, 1, Cout]`, for R rows of (`timesteps [R or 1]`,
        `global_cond [R or 1, G]`). They depend on the step and the observation only, so inference computes them
        for all DDIM steps at once: one GEMM per block per call instead of one per step (`DiffusionModel.sample`)."""
        rows = max(timesteps.shape[0], global_cond.shape[0])
        cond = torch.cat([self.step_embed(timesteps).expand(rows, -1), global_cond.expand(rows, -1)], dim=-1)
        return [tuple(block.film(cond)[:, None, :].chunk(2, dim=2)) for block in self.res_blocks()]

    def forward_time_major(self, x: torch.Tensor, timesteps: torch.Tensor | None = None,
                           global_cond: torch.Tensor | None = None,
                           film: Sequence[tuple[torch.Tensor, ...]] | None = None) -> torch.Tensor:
        """`forward` for inference, in time-major layout (`time_major.py`), 1.5-1.8x faster at B = 8 on a CPU.

        `timesteps` and `global_cond` may have batch 1 when every row shares them (one observation's N
        proposals at one DDIM step): the FiLM terms are then computed once and broadcast over the B rows of `x`.
        `film`, instead of those two: the terms `film_terms` gives, for this step."""
        terms = iter(self.film_terms(timesteps, global_cond) if film is None else film)
        h, skips = x, []  # [B, Tp, Da]
        for res1, res2, down in self.down:
            h = res2.forward_time_major(res1.forward_time_major(h, *next(terms)), *next(terms))
            skips.append(h)
            h = time_major.conv1d(down, h) if isinstance(down, nn.Conv1d) else h
        for res in self.mid:
            h = res.forward_time_major(h, *next(terms))
        for res1, res2, up in self.up:
            h = torch.cat([h, skips.pop()], dim=2)
            h = res2.forward_time_major(res1.forward_time_major(h, *next(terms)), *next(terms))
            h = time_major.conv_transpose1d(up, h)
        return time_major.conv1d(self.final[1], self.final[0].forward_time_major(h))  # [B, Tp, Da]


# ----------------------------------------------------------------------------- grounding targets
# Table xy of the named object and place, normalized around the seen region's centre (tasks/README.md: x 0.38-0.54,
# y -0.40..-0.12 m), 10 cm per unit, so the targets are of order 1.
GROUNDING_CENTER = (0.46, -0.26)
GROUNDING_SCALE = 0.10
GROUNDING_DIM = 4  # object x, y, place x, y


def grounding_targets(scene: dict) -> np.ndarray:
    """A recorded episode's grounding targets, float32 `[4]`: the named object's and its place's start xy,
    normalized. `scene` is the episode meta's scene (objects with their start positions, `target` naming the
    object and, for tasks with one, the place; push_button has none and uses the object for both). They count at
    the episode's first tick only (`WindowData.grounding_batch`)."""
    by_name = {o["name"]: o for o in scene["objects"]}
    target = scene["target"]
    try:
        obj = by_name[target["object"]]["position"][:2]
        place = by_name[target.get("place", target["object"])]["position"][:2]
    except KeyError as exc:
        raise ValueError(f"scene target {target} names an object not in the scene ({exc})") from exc
    xy = (np.asarray([*obj, *place], dtype=np.float64) - np.tile(GROUNDING_CENTER, 2)) / GROUNDING_SCALE
    return xy.astype(np.float32)


# ----------------------------------------------------------------------------- the whole model
def _schedulers(config: DiffusionConfig):
    from diffusers import DDIMScheduler, DDPMScheduler

    common = dict(num_train_timesteps=config.num_train_timesteps, beta_schedule=config.beta_schedule,
                  clip_sample=config.clip_sample, prediction_type=config.prediction_type)
    train = DDPMScheduler(**common)
    infer = DDIMScheduler(**common, set_alpha_to_one=True, steps_offset=0)
    infer.set_timesteps(config.num_inference_steps)
    return train, infer


class DiffusionModel(nn.Module):
    """Encoders + U-Net + normalization statistics (buffers, saved in model.safetensors) + schedulers."""

    def __init__(self, config: DiffusionConfig | None = None, device: str | torch.device | None = None):
        super().__init__()
        self.config = config = config or DiffusionConfig()
        self.encoders = nn.ModuleDict({cam: ResNet18Encoder(config) for cam in CAMERAS})
        self.text = InstructionEncoder(config)
        self.unet = ConditionalUnet1D(config)
        self.grounding = nn.Linear(config.image_feature_dim, GROUNDING_DIM) if config.grounding_weight > 0 else None
        # Per-dimension min/max of the training data; identity ([-1, 1]) until set_normalization is called.
        self.register_buffer("action_min", -torch.ones(ACTION_DIM))
        self.register_buffer("action_max", torch.ones(ACTION_DIM))
        self.register_buffer("state_min", -torch.ones(STATE_FEATURE_DIM))
        self.register_buffer("state_max", torch.ones(STATE_FEATURE_DIM))
        self.noise_scheduler, self.sample_scheduler = _schedulers(config)
        # channels_last halves the encoders' CPU time (oneDNN NHWC kernels; measured fwd+bwd 0.61 s -> 0.31 s).
        self.encoders.to(memory_format=torch.channels_last)
        self.to(device if device is not None else default_device())

    @property
    def device(self) -> torch.device:
        return self.action_min.device

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    # ------------------------------------------------------------ normalization
    def set_normalization(self, actions: np.ndarray | torch.Tensor, states: np.ndarray | torch.Tensor) -> None:
        """Per-dim min/max from training data: `actions [M, 7]`, raw `states [M, 8]` (features computed here)."""
        a = torch.as_tensor(np.asarray(actions), dtype=torch.float32).reshape(-1, ACTION_DIM)
        s = state_features(torch.as_tensor(np.asarray(states), dtype=torch.float32).reshape(-1, STATE_DIM))
        if not (torch.isfinite(a).all() and torch.isfinite(s).all()) or len(a) == 0 or len(s) == 0:
            raise ValueError("normalization statistics need at least one finite action and state")
        with torch.no_grad():
            self.action_min.copy_(a.min(0).values)
            self.action_max.copy_(a.max(0).values)
            self.state_min.copy_(s.min(0).values)
            self.state_max.copy_(s.max(0).values)

    def _center_half(self, lo: torch.Tensor, hi: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return (hi + lo) / 2, ((hi - lo) / 2).clamp(min=self.config.norm_min_half_range)

    def normalize_actions(self, a: torch.Tensor) -> torch.Tensor:
        c, h = self._center_half(self.action_min, self.action_max)
        return (a - c) / h

    def unnormalize_actions(self, a: torch.Tensor) -> torch.Tensor:
        c, h = self._center_half(self.action_min, self.action_max)
        return a * h + c

    def normalize_state(self, state: torch.Tensor) -> torch.Tensor:
        c, h = self._center_half(self.state_min, self.state_max)
        return (state_features(state) - c) / h

    # ------------------------------------------------------------------ encode
    def encode_observations(self, images: dict[str, torch.Tensor], state: torch.Tensor,
                            instructions: Sequence[str], generator: torch.Generator | None = None,
                            augment: bool = False) -> torch.Tensor:
        """`images[cam]` uint8 `[B, To, S, S, 3]`, `state [B, To, 8]`, B instructions -> `global_cond [B, G]`.

        With `augment` each image gets a random shift of up to `config.random_shift` pixels (drawn from `generator`).
        """
        b, to = state.shape[:2]
        text = self.text(instructions)  # [B, Dt]
        per_image = text.repeat_interleave(to, dim=0) if self.config.image_film else None  # [B*To, Dt]
        feats = []
        for cam in CAMERAS:
            x = images[cam].to(self.device)
            x = x.reshape(b * to, *x.shape[2:]).permute(0, 3, 1, 2).float().div_(127.5).sub_(1.0)  # [B*To,3,S,S]
            if augment and self.config.random_shift:
                x = random_shift(x, self.config.random_shift, generator or torch.Generator(x.device).manual_seed(0),
                                 group=to)
            x = x.contiguous(memory_format=torch.channels_last)
            feats.append(self.encoders[cam](x, per_image).reshape(b, to, -1))  # [B, To, F]
        feats.append(self.normalize_state(state.to(self.device, torch.float32)))  # [B, To, Fs]
        obs = torch.cat(feats, dim=-1).reshape(b, -1)  # [B, To * (cams * F + Fs)]
        return torch.cat([obs, text], dim=-1)  # [B, G]

    # ------------------------------------------------------------------- train
    def predict_grounding(self, global_cond: torch.Tensor) -> torch.Tensor:
        """`[B, G]` -> `[B, 4]`: the grounding head on the current tick's overhead feature (see grounding_weight)."""
        if self.grounding is None:
            raise ValueError("this model has no grounding head (DiffusionConfig.grounding_weight = 0)")
        start = (self.config.n_obs_steps - 1) * self.config.obs_feature_dim  # the current tick; overhead first
        return self.grounding(global_cond[:, start:start + self.config.image_feature_dim])

    def grounding_loss(self, images: dict[str, torch.Tensor], state: torch.Tensor, instructions: Sequence[str],
                       targets: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """The grounding head's mean squared error against `targets [B, 4]` on its own batch (the observations
        encoded afresh; augmented in training mode): the counterfactual term of `grounding_counterfactual`."""
        cond = self.encode_observations(images, state, instructions, generator=generator, augment=self.training)
        return self._grounding_error(cond, targets).mean()

    def _grounding_error(self, cond: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        """`[B]`: the grounding head's squared error per row, averaged over the 4 target coordinates."""
        return ((self.predict_grounding(cond) - targets.to(self.device, torch.float32)) ** 2).mean(dim=1)

    def compute_loss(self, images: dict[str, torch.Tensor], state: torch.Tensor, instructions: Sequence[str],
                     actions: torch.Tensor, generator: torch.Generator | None = None,
                     grounding: tuple[torch.Tensor, torch.Tensor] | None = None,
                     parts: dict[str, float] | None = None) -> torch.Tensor:
        """DDPM loss on a batch: `actions [B, Tp, 7]` (raw), the rest as in `encode_observations`; images are
        augmented in training mode only. `generator` drives the augmentation, noise and timesteps.

        `grounding` = (targets `[B, 4]`, mask `[B]`) adds grounding_weight x the grounding head's mean squared
        error over the rows the mask keeps (when the model has one). `parts`, if given, receives the two terms as floats."""
        cond = self.encode_observations(images, state, instructions, generator=generator, augment=self.training)
        aux = None
        if grounding is not None and self.grounding is not None:
            target, mask = grounding
            err = self._grounding_error(cond, target) * mask.to(self.device, torch.float32)  # [B]
            aux = err.sum() / mask.sum().clamp(min=1.0)
        x0 = self.normalize_actions(actions.to(self.device, torch.float32))  # [B, Tp, Da] in about [-1, 1]
        k = self.config.train_noise_samples
        if k > 1:  # K (noise, timestep) draws per encoded observation: [B*K, ...], the encoders run once
            cond, x0 = cond.repeat_interleave(k, dim=0), x0.repeat_interleave(k, dim=0)
        gen_kw = {"generator": generator} if generator is not None else {}
        noise = torch.randn(x0.shape, device=self.device, **gen_kw)
        t = torch.randint(0, self.config.num_train_timesteps, (x0.shape[0],), device=self.device, **gen_kw)
        noisy = self.noise_scheduler.add_noise(x0, noise, t)
        pred = self.unet(noisy, t, cond)
        loss = F.mse_loss(pred, noise if self.config.prediction_type == "epsilon" else x0)
        if parts is not None:
            parts["diffusion"] = float(loss.detach())
            if aux is not None:
                parts["grounding"] = float(aux.detach())
        return loss if aux is None else loss + self.config.grounding_weight * aux

    # ------------------------------------------------------------------ sample
    @torch.no_grad()
    def sample(self, global_cond: torch.Tensor, noise: torch.Tensor, time_major: bool = False) -> torch.Tensor:
        """DDIM (eta = 0, deterministic given the noise): `global_cond [B, G]` (or `[1, G]`: one observation for
        every row), `noise [B, Tp, 7]` -> raw actions `[B, Tp, 7]` (unnormalized, not yet clipped). `time_major`:
        the U-Net in its time-major inference form (`time_major.py`), faster on a CPU; see DiffusionPolicy."""
        if global_cond.ndim != 2 or global_cond.shape[0] not in (1, noise.shape[0]):
            raise ValueError(f"global_cond must be [{noise.shape[0]}, G] or [1, G] for noise of batch "
                             f"{noise.shape[0]}; got {tuple(global_cond.shape)}")
        sched = self.sample_scheduler
        x = noise.to(self.device, torch.float32)
        if time_major:  # the FiLM terms of all steps in one pass: rows (step, cond row), step-major
            c = global_cond.shape[0]
            steps = torch.tensor([int(t) for t in sched.timesteps], device=self.device, dtype=torch.long)
            film = self.unet.film_terms(steps.repeat_interleave(c), global_cond.repeat(len(steps), 1))
        else:
            global_cond = global_cond.expand(x.shape[0], -1)
        for i, t in enumerate(sched.timesteps):
            if time_major:
                eps = self.unet.forward_time_major(x, film=[(s[i * c:(i + 1) * c], b[i * c:(i + 1) * c])
                                                            for s, b in film])
            else:
                tt = torch.full((global_cond.shape[0],), int(t), device=self.device, dtype=torch.long)
                eps = self.unet(x, tt, global_cond)
            x = sched.step(eps, int(t), x).prev_sample
        return self.unnormalize_actions(x)

    # --------------------------------------------------------------- save/load
    NORMALIZATION_KEYS = ("action_min", "action_max", "state_min", "state_max")

    def save_pretrained(self, folder: str | Path, weights_dtype: torch.dtype | None = None) -> Path:
        """Write `config.json` + `model.safetensors` (weights and normalization statistics) atomically.
        `weights_dtype=torch.float16` stores the network's weights in half precision (the shipped form, half the
        size); the normalization statistics stay fp32, since they scale every action. The loader casts back."""
        if weights_dtype not in (None, torch.float32, torch.float16, torch.bfloat16):
            raise ValueError(f"weights_dtype must be None, torch.float32, torch.float16 or torch.bfloat16, "
                             f"got {weights_dtype!r}")
        state = {k: (v.to(weights_dtype) if weights_dtype is not None and v.is_floating_point()
                     and k not in self.NORMALIZATION_KEYS else v)
                 for k, v in self.state_dict().items()}
        folder = Path(folder)
        with atomic_folder(folder) as tmp:
            self.config.save(tmp / CONFIG_NAME)
            save_tensors(state, tmp / WEIGHTS_NAME, metadata={"format": "pt", "model": "DiffusionModel"})
        return folder

    @classmethod
    def from_pretrained(cls, folder: str | Path, device: str | torch.device | None = None) -> "DiffusionModel":
        """Load a checkpoint folder; a missing, corrupt or mismatched file raises a clear error."""
        model = load_weights_folder(folder, DiffusionConfig, lambda c: cls(c, device="cpu"), "Diffusion Policy")
        return model.to(device if device is not None else default_device())
