"""`DiffusionConfig`: every size and training hyperparameter of the Diffusion Policy base, saved as config.json.

The architecture follows Chi et al. (Diffusion Policy, CNN variant): a ResNet-18-topology encoder per camera with
GroupNorm and spatial-softmax keypoints, a 1-D temporal U-Net with FiLM conditioning on the observation features,
DDPM training with epsilon prediction and DDIM sampling. `default` is sized to train on one CPU core;
`paper` restores the published encoder width and U-Net size; `tiny` is for tests.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from rover_drake.checkpoints import JsonConfig
from rover_drake.interfaces import CAMERAS

STATE_FEATURE_DIM = 11  # xyz, sin(rpy), cos(rpy), one-hot gripper: roll sits near +-pi and would wrap otherwise
CAMERA_SIZE = 128  # the cameras' native resolution (docs/interfaces.md); other sizes are accepted and resized


@dataclass
class DiffusionConfig(JsonConfig):
    """Hyperparameters; each comment says what the value is and why it has that default."""

    CONFIG_LABEL = "Diffusion Policy config"  # in error messages (JsonConfig)

    # --- observation / action windows (Chi et al.: To=2, Tp=16, Ta=8) ---
    n_obs_steps: int = 2  # To: observations conditioned on (current + one past), gives velocity cues
    horizon: int = 16  # Tp: actions predicted per denoising; longer than Ta for temporal consistency
    n_action_steps: int = 8  # Ta: actions returned per call (the chunk), taken from index To-1 of the horizon
    # --- vision: one ResNet-18-topology encoder per camera ---
    image_size: int = 64  # encoder input side; the 128 px cameras are area-downsampled (4x fewer FLOPs than 128)
    encoder_width: int = 16  # base width of the ResNet-18 (paper 64); channels w, 2w, 4w, 8w; FLOPs scale with w^2
    encoder_stem_pool: bool = False  # the stem's 3x3/2 max-pool; off at 64 px so layer4 keeps a 4x4 map
    encoder_groups: int = 8  # GroupNorm groups (BatchNorm is a poor fit for EMA and small batches; Chi et al.)
    spatial_keypoints: int = 32  # spatial-softmax keypoints per camera (each gives an expected (x, y))
    image_feature_dim: int = 64  # per-camera feature after the linear on the keypoints
    random_shift: int = 4  # training augmentation: pad by this many pixels (replicate) and random-crop back, one
    # offset per window (its To frames share it); at 64 px an overhead pixel is about 1.9 cm, a 4 cm cube ~2 px
    overhead_crop: tuple[int, int, int] | None = None  # (row, col, side) of a square window of the native 128 px
    # overhead image, cut before the resize. The overhead camera sees ~1.2 m of table, the objects of every
    # condition lie in rows 56-98, cols 26-85 (tasks/regions.py through the camera), so (38, 22, 64) keeps them
    # all at the native 0.95 cm per pixel: a cube is ~4 px where the whole frame at 64 px leaves ~2 px, at the
    # same encoder cost. None: the whole frame
    # --- text and state ---
    # "words": lower-case words hashed (crc32) into buckets, a [CLS] token, a small bidirectional transformer; the
    # object to act on is named by colour, and which colour plays which role ("the red bowl into the blue bowl")
    # is word order, so words and attention are the units to learn. "bytes": the first models' byte conv + mean
    # pool, which did not learn to pick the named button (config.json files without this field used it).
    text_encoder: str = "words"
    text_embed_dim: int = 32  # the pooled instruction feature size (and the byte encoder's width)
    text_width: int = 64  # word encoder width
    text_layers: int = 2  # word encoder transformer blocks
    text_heads: int = 4
    text_word_buckets: int = 512  # hash buckets for words; the instruction templates use a few dozen words
    text_max_words: int = 24  # longer instructions are truncated
    text_max_len: int = 64  # byte encoder: byte tokens (BOS + bytes + EOS)
    text_kernel_size: int = 5  # byte encoder: a 1-D conv over byte embeddings before the mean pool
    image_film: bool = False  # FiLM every encoder stage on the instruction (RT-1's early fusion), so the keypoints
    # can follow the named object: with the instruction only in the U-Net's conditioning, the policy can act on the
    # wrong block or button. Zero-initialized: a new FiLM starts as the identity over warm-started encoders
    grounding_weight: float = 0.0  # > 0 adds an auxiliary loss (ours): a linear head on the current overhead
    # feature predicts the table xy of the named object and its place (from the demonstrations' scene) at each
    # episode's first tick, the one tick where only the words tell which object: later, the arm's motion toward
    # it tells too, so a head trained on every tick learns the motion, not the words.
    # Only FiLM lets that feature depend on the words. 0: no head
    grounding_counterfactual: bool = False  # also train the grounding head on each first frame under the
    # instruction rewritten to name the other object (`Task.counterfactual`; pick_place only), its target that
    # object's xy: the same pixels, so only the words can move the estimate.
    # --- 1-D conditional U-Net ---
    down_dims: tuple[int, ...] = (64, 128, 256)  # channels per level (paper 256, 512, 1024); horizon / 2^(L-1) >= 1
    kernel_size: int = 5  # temporal conv kernel (Chi et al.)
    n_groups: int = 8  # GroupNorm groups in the U-Net blocks
    diffusion_step_embed_dim: int = 64  # sinusoidal timestep embedding width (paper 128)
    # --- diffusion (diffusers schedulers) ---
    num_train_timesteps: int = 100  # DDPM steps at training time (Chi et al.)
    beta_schedule: str = "squaredcos_cap_v2"  # cosine schedule (Nichol & Dhariwal); Chi et al.'s choice
    num_inference_steps: int = 10  # DDIM steps at inference: 10x fewer network calls than DDPM's 100
    prediction_type: str = "epsilon"  # the network predicts the added noise
    clip_sample: bool = True  # clip the predicted clean sample to [-1, 1] (the normalized action range)
    # --- normalization ---
    norm_min_half_range: float = 1e-2  # per-dim min/max to [-1, 1]; a (near-)constant dim gets this half range
    # --- training ---
    batch_size: int = 64
    lr: float = 3e-4  # higher than Chi's 1e-4: the model is ~20x smaller and runs far fewer steps on CPU
    weight_decay: float = 1e-6  # Chi et al.'s U-Net value
    betas: tuple[float, float] = (0.95, 0.999)  # Chi et al.
    warmup_steps: int = 200  # linear warmup (Chi et al. use 500 on far longer runs)
    lr_schedule: str = "cosine"  # after warmup: "cosine" decay to 0 over the run (Chi et al.) or "constant"
    grad_clip: float = 1.0
    train_noise_samples: int = 1  # (noise, timestep) draws per encoded window; >1 cuts the loss variance for the
    # price of U-Net passes only (the encoders run once); 1 is Chi et al.'s standard
    start_window_fraction: float = 0.0  # share of each batch drawn from the episodes' first windows (ours). The
    # choice of object is made there, from the words alone, and then carried on by the motion; uniform windows
    # give it 3% of the samples (one of ~34 per episode)
    ema_power: float = 0.75  # EMA decay = 1 - (1 + step)^-power, capped at ema_max_decay (Chi et al.'s EMA)
    ema_max_decay: float = 0.9999
    epochs: int = 100
    seed: int = 0
    preset_name: str = "default"
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "DiffusionConfig":
        if isinstance(data, dict) and "text_encoder" not in data:
            data = dict(data, text_encoder="bytes")  # written before the field existed: the byte encoder
        return super().from_dict(data)

    def __post_init__(self) -> None:
        from rover_drake.fields import check_fields

        check_fields(self)  # types first (presets' overrides, --set): "DiffusionConfig.lr must be a number, got 'x'"
        self.down_dims = tuple(int(d) for d in self.down_dims)
        self.betas = tuple(float(b) for b in self.betas)
        if isinstance(self.overhead_crop, list):  # from JSON
            self.overhead_crop = tuple(self.overhead_crop)
        self.validate()

    # ------------------------------------------------------------------ checks
    def validate(self) -> None:
        """Raise ValueError naming the first inconsistent field."""
        pos = {k: getattr(self, k) for k in (
            "n_obs_steps", "horizon", "n_action_steps", "image_size", "encoder_width", "encoder_groups",
            "spatial_keypoints", "image_feature_dim", "text_max_len", "text_embed_dim", "text_kernel_size",
            "kernel_size", "n_groups", "diffusion_step_embed_dim", "num_train_timesteps", "num_inference_steps",
            "batch_size", "epochs", "train_noise_samples", "text_width", "text_layers", "text_heads",
            "text_word_buckets", "text_max_words")}
        for name, value in pos.items():
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"DiffusionConfig.{name} must be a positive int, got {value!r}")
        if self.n_obs_steps - 1 + self.n_action_steps > self.horizon:
            raise ValueError(f"DiffusionConfig: n_obs_steps - 1 + n_action_steps = "
                             f"{self.n_obs_steps - 1 + self.n_action_steps} must be <= horizon={self.horizon}")
        if not self.down_dims or any(d <= 0 for d in self.down_dims):
            raise ValueError(f"DiffusionConfig.down_dims must be positive channel counts, got {self.down_dims}")
        if self.horizon % (2 ** (len(self.down_dims) - 1)):
            raise ValueError(f"DiffusionConfig.horizon={self.horizon} must be divisible by 2^(len(down_dims)-1)="
                             f"{2 ** (len(self.down_dims) - 1)} (one halving per U-Net level but the last)")
        for d in self.down_dims:
            if d % self.n_groups:
                raise ValueError(f"DiffusionConfig.down_dims entry {d} must be divisible by n_groups={self.n_groups}")
        if self.encoder_width % self.encoder_groups:
            raise ValueError(f"DiffusionConfig.encoder_width={self.encoder_width} must be divisible by "
                             f"encoder_groups={self.encoder_groups}")
        if self.kernel_size % 2 == 0 or self.text_kernel_size % 2 == 0:
            raise ValueError("DiffusionConfig.kernel_size and text_kernel_size must be odd (same-length convs)")
        if self.diffusion_step_embed_dim % 2:
            raise ValueError("DiffusionConfig.diffusion_step_embed_dim must be even (sin and cos halves)")
        if self.num_inference_steps > self.num_train_timesteps:
            raise ValueError(f"DiffusionConfig.num_inference_steps={self.num_inference_steps} must be <= "
                             f"num_train_timesteps={self.num_train_timesteps}")
        if self.beta_schedule not in ("linear", "scaled_linear", "squaredcos_cap_v2"):
            raise ValueError(f"DiffusionConfig.beta_schedule must be linear, scaled_linear or squaredcos_cap_v2, "
                             f"got {self.beta_schedule!r}")
        if self.prediction_type not in ("epsilon", "sample"):
            raise ValueError(f"DiffusionConfig.prediction_type must be 'epsilon' or 'sample', "
                             f"got {self.prediction_type!r}")
        if not isinstance(self.image_film, bool):
            raise ValueError(f"DiffusionConfig.image_film must be true or false, got {self.image_film!r}")
        if isinstance(self.grounding_weight, bool) or not isinstance(self.grounding_weight, (int, float)) \
                or not self.grounding_weight >= 0:
            raise ValueError(f"DiffusionConfig.grounding_weight must be a number >= 0, got {self.grounding_weight!r}")
        if isinstance(self.start_window_fraction, bool) or not isinstance(self.start_window_fraction, (int, float)) \
                or not 0.0 <= self.start_window_fraction < 1.0:
            raise ValueError(f"DiffusionConfig.start_window_fraction must be in [0, 1), "
                             f"got {self.start_window_fraction!r}")
        if self.grounding_weight > 0 and not self.image_film:
            raise ValueError("DiffusionConfig.grounding_weight > 0 needs image_film=true: without FiLM the overhead "
                             "feature cannot depend on the instruction, so it cannot locate the named object")
        if not isinstance(self.grounding_counterfactual, bool):
            raise ValueError(f"DiffusionConfig.grounding_counterfactual must be true or false, "
                             f"got {self.grounding_counterfactual!r}")
        if self.grounding_counterfactual and not self.grounding_weight > 0:
            raise ValueError("DiffusionConfig.grounding_counterfactual=true needs grounding_weight > 0: it trains "
                             "the grounding head")
        if self.text_encoder not in ("words", "bytes"):
            raise ValueError(f"DiffusionConfig.text_encoder must be 'words' or 'bytes', got {self.text_encoder!r}")
        if self.text_width % self.text_heads:
            raise ValueError(f"DiffusionConfig.text_width={self.text_width} must be divisible by "
                             f"text_heads={self.text_heads}")
        if self.text_max_len < 3:
            raise ValueError("DiffusionConfig.text_max_len must be >= 3 (BOS, a byte, EOS)")
        if self.random_shift < 0 or self.random_shift >= self.image_size // 2:
            raise ValueError(f"DiffusionConfig.random_shift must be in [0, image_size/2), got {self.random_shift}")
        crop = self.overhead_crop
        if crop is not None:
            if not isinstance(crop, tuple) or len(crop) != 3 or any(isinstance(v, bool) or not isinstance(v, int)
                                                                    for v in crop):
                raise ValueError(f"DiffusionConfig.overhead_crop must be null or [row, col, side] (ints, pixels of "
                                 f"the native {CAMERA_SIZE} px overhead image), got {crop!r}")
            row, col, side = crop
            if side < 1 or row < 0 or col < 0 or row + side > CAMERA_SIZE or col + side > CAMERA_SIZE:
                raise ValueError(f"DiffusionConfig.overhead_crop={list(crop)} must lie inside the "
                                 f"{CAMERA_SIZE}x{CAMERA_SIZE} overhead image (row, col >= 0, row/col + side <= "
                                 f"{CAMERA_SIZE}, side >= 1)")
        min_side = self.image_size // (2 ** 4 if not self.encoder_stem_pool else 2 ** 5)
        if min_side < 1:
            raise ValueError(f"DiffusionConfig.image_size={self.image_size} is too small for the ResNet-18 "
                             f"downsampling (feature map would be empty)")
        if not self.norm_min_half_range > 0:
            raise ValueError("DiffusionConfig.norm_min_half_range must be > 0")
        if not (self.lr > 0 and self.weight_decay >= 0 and self.grad_clip > 0 and self.warmup_steps >= 0):
            raise ValueError("DiffusionConfig: lr and grad_clip must be > 0, weight_decay and warmup_steps >= 0")
        if self.lr_schedule not in ("cosine", "constant"):
            raise ValueError(f"DiffusionConfig.lr_schedule must be 'cosine' or 'constant', got {self.lr_schedule!r}")
        if not 0.0 <= self.ema_max_decay < 1.0 or self.ema_power <= 0:
            raise ValueError("DiffusionConfig: ema_max_decay must be in [0, 1) and ema_power > 0")

    # ----------------------------------------------------------------- derived
    @property
    def feature_map_side(self) -> int:
        """Side of the layer4 feature map the spatial softmax sees."""
        side = self.image_size // 2  # stem conv stride 2
        if self.encoder_stem_pool:
            side = side // 2
        return max(1, side // 8)  # layers 2, 3, 4 halve it

    @property
    def obs_feature_dim(self) -> int:
        """Per-observation-step feature: every camera + the state features."""
        return len(CAMERAS) * self.image_feature_dim + STATE_FEATURE_DIM

    @property
    def global_cond_dim(self) -> int:
        """FiLM conditioning (besides the timestep): To observation features, then the instruction feature."""
        return self.n_obs_steps * self.obs_feature_dim + self.text_embed_dim

    # ----------------------------------------------------------------- presets
    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "DiffusionConfig":
        """`default`: trainable on one CPU core. `paper`: Chi et al.'s sizes (ResNet-18 width 64, 96 px with the
        stem pool, U-Net 256/512/1024, step embedding 128; far too slow for CPU). `tiny`: unit tests."""
        presets = {
            "default": dict(),
            "paper": dict(image_size=96, encoder_width=64, encoder_stem_pool=True, down_dims=(256, 512, 1024),
                          diffusion_step_embed_dim=128, lr=1e-4, warmup_steps=500, text_embed_dim=64),
            "tiny": dict(horizon=8, n_action_steps=4, image_size=32, encoder_width=8, encoder_groups=4,
                         spatial_keypoints=8, image_feature_dim=16, random_shift=0, text_max_len=32,
                         text_embed_dim=16, text_encoder="bytes", text_width=32, text_layers=1, text_heads=2,
                         text_word_buckets=64, down_dims=(32, 64), n_groups=4, diffusion_step_embed_dim=16,
                         batch_size=32, lr=3e-3, warmup_steps=10, lr_schedule="constant", train_noise_samples=16,
                         ema_max_decay=0.9, epochs=5),
        }
        if name not in presets:
            raise ValueError(f"unknown DiffusionConfig preset {name!r}; known presets: {sorted(presets)}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"unknown DiffusionConfig fields {unknown}; known fields: {sorted(known)}")
        values = dict(presets[name], preset_name=name)
        values.update(overrides)
        return cls(**values)
