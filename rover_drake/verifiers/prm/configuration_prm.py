"""`PrmConfig`: every size and training hyperparameter of the RoVer process reward model, saved as config.json."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from rover_drake.checkpoints import JsonConfig
from rover_drake.interfaces import ACTION_DIM, CAMERAS, POSE_DIM, STATE_DIM  # noqa: F401  (re-exported)

PERCEPTIONS = ("vit", "dp", "locator")  # PrmConfig.perception
LOCATOR_PREFIX_TOKENS = 4  # perception "locator": geometry, object, place, estimates (locator_perception.py)
REWARD_FORMS = ("head", "estimate")  # PrmConfig.reward_form; also what a trained model may score by at test time
DIRECTION_FORMS = ("head", "estimate")  # PrmConfig.direction_form


def check_score_form(form: str | None) -> str | None:
    """A test-time score form: None (as trained) or one of REWARD_FORMS; anything else raises ValueError."""
    if form is not None and form not in REWARD_FORMS:
        raise ValueError(f"score form must be None (as trained) or one of {REWARD_FORMS}, got {form!r}")
    return form


@dataclass
class PrmConfig(JsonConfig):
    """Architecture and training hyperparameters (names follow the paper's verifier table)."""

    CONFIG_LABEL = "PRM config"  # in error messages (JsonConfig)

    # --- backbone (GPT-2 style, pre-LN) ---
    hidden_size: int = 128
    num_layers: int = 4
    num_heads: int = 4
    ffn_mult: int = 4
    dropout: float = 0.1
    max_positions: int = 1024
    # --- vision: a ViT giving a global (CLS) token and patch tokens per camera ---
    image_size: int = 128
    patch_size: int = 16
    vision_width: int = 128
    vision_layers: int = 2
    vision_heads: int = 4
    freeze_vision: bool = False
    # "vit": the paper's layout (this ViT + Perceiver Resampler). "dp": a trained Diffusion Policy's frozen
    # per-camera encoders, one token per camera (dp_perception.py); perception_config is then that DP's config
    # and perception_checkpoint the folder its weights were copied from (a note; the PRM saves its own copy).
    # "locator": a trained locator verifier, frozen: its keypoints' geometry, the features under them and its
    # head's estimates, four tokens (locator_perception.py); perception_config is then the locator's config.
    perception: str = "vit"
    # ours, perception "locator" only: False drops the table's absolute x, y from the prefix (the tool's in the state
    # token, the keypoints' in the geometry token; the offsets between them stay), so that what the PRM reads does
    # not change when a whole scene moves on the table: positions it never trained on read as ones it did.
    locator_absolute: bool = True
    perception_config: dict[str, Any] = field(default_factory=dict)
    perception_checkpoint: str = ""
    # --- Perceiver Resampler over the patch tokens ---
    resampler_latents: int = 9
    resampler_depth: int = 3
    resampler_dim_head: int = 128
    resampler_heads: int = 4
    # --- text: byte-level tokenizer + small causal transformer, one token out ---
    text_max_len: int = 64
    text_width: int = 128
    text_layers: int = 2
    text_heads: int = 4
    text_embed_dim: int = 128  # the text feature size before the linear to H (CLIP: 512)
    freeze_text: bool = False
    # --- inputs / outputs ---
    state_dim: int = STATE_DIM
    action_dim: int = ACTION_DIM
    dir_dim: int = POSE_DIM
    # --- anchor-centered sampling (paper Sec. 3.2) ---
    sigma_base: float = 0.1
    k_adapt: float = 0.5  # with k=0.5 about 60% of "better" samples are closer than the anchor, all "worse" farther
    sigma_min: float = 0.01
    num_better: int = 2
    num_worse: int = 2
    # ours (sampling.anchor_scales): a share `far_fraction` of the anchors drawn at sigma_far instead, as far from
    # the expert as a base policy's proposals; 0 = the paper's single scale. The test-time expansion scale still
    # defaults to sigma_base.
    sigma_far: float = 0.0
    far_fraction: float = 0.5
    far_losses: str = "both"  # "direction": the far tuples train the direction head only, the reward ranks near ones
    # --- policy-proposal tuples (ours, policy_tuples.py): where a tick has recorded base-policy proposals, this
    # share of its tuples is drawn from them instead of around the expert; 0 = the paper's anchors only ---
    policy_tuple_fraction: float = 0.0
    policy_expansion_sigma: float = 0.1  # RoVer's random-expansion sigma, so the tuples look like what it ranks
    # ours (policy_tuples.sample_cone_tuples): this share of the ticks with proposals trains on one proposal and a
    # cone grown from it (steps of policy_expansion_sigma within cone_alpha_deg of an axis drawn within
    # cone_axis_deg of the way to the expert): the fine ranking RoVer-DG asks of the reward. 0 = none.
    cone_tuple_fraction: float = 0.0
    cone_alpha_deg: float = 30.0  # RoVer-DG's default cone (TtsConfig.alpha)
    cone_axis_deg: float = 90.0  # wider than a learned direction's typical error at a policy's proposals
    # --- training ---
    lambda_dir: float = 1.0
    lambda_rew: float = 1.0
    # ours: weight of an auxiliary regression of the expert's 6-D pose action from the observation prefix (a
    # linear head on the last prefix token). RoVer must order candidates a few hundredths apart, which needs the
    # prefix to encode where the expert goes that precisely; ranking losses alone teach it slowly. 0 = the
    # paper's loss, and no head.
    lambda_expert: float = 0.0
    # "head": the paper's reward head alone. "estimate" (ours): the reward head plus -|a_pose - e|^2 / (2 tau^2),
    # with e the prefix's expert-pose estimate (the expert head) and tau learned. The BT loss then also shapes
    # e, and the reward is a distance to a point estimate: the expert head alone, used as a ranker, ordered the
    # DP's proposals better than the reward head of the same model (PRM card).
    reward_form: str = "head"
    # "head": the paper's direction head. "estimate" (ours): the unit way from the candidate to the expert head's
    # estimate e, (e - a_pose) / |e - a_pose| (the head's where they coincide); the cosine direction loss then
    # trains e. Far from the expert, the way to a point estimate errs by the estimate's error over the distance,
    # where a head conditioned on the candidate has to extrapolate. Needs the expert head (lambda_expert > 0).
    direction_form: str = "head"
    # ours: one more prefix token, a summary of the base policy's N proposals at this tick (their pose mean and
    # spread, `proposal_summary`), and the expert head then estimates a correction to their mean. Where the
    # proposals' mean locates the expert better than this PRM's perception does (a policy at its training states),
    # the verifier starts from it and learns where it is wrong.
    # Scoring needs the tick's proposals: `RoVerPrm.condition(cache, proposals)`; training only ticks that have them.
    proposal_context: bool = False
    lr: float = 3e-4
    weight_decay: float = 0.01
    grad_clip: float = 1.0
    batch_size: int = 32
    epochs: int = 20
    warmup_steps: int = 100
    seed: int = 0
    train_share_prefix: bool = True  # run each observation's prefix once per batch (exact; see RoVerPrm.forward)
    preset_name: str = "small"
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from rover_drake.fields import check_fields

        check_fields(self)  # types first (presets' overrides, --set): "PrmConfig.dropout must be a number, got 'x'"
        self.validate()

    # ------------------------------------------------------------------ checks
    def validate(self) -> None:
        """Raise ValueError naming the first inconsistent field."""
        pos = {
            "hidden_size": self.hidden_size, "num_layers": self.num_layers, "num_heads": self.num_heads,
            "image_size": self.image_size, "patch_size": self.patch_size, "vision_width": self.vision_width,
            "vision_heads": self.vision_heads, "resampler_latents": self.resampler_latents,
            "resampler_dim_head": self.resampler_dim_head, "resampler_heads": self.resampler_heads,
            "text_max_len": self.text_max_len, "text_width": self.text_width, "text_heads": self.text_heads,
            "text_embed_dim": self.text_embed_dim, "batch_size": self.batch_size, "ffn_mult": self.ffn_mult,
        }
        for name, value in pos.items():
            if not isinstance(value, int) or value <= 0:
                raise ValueError(f"PrmConfig.{name} must be a positive int, got {value!r}")
        for name, value, heads in (("hidden_size", self.hidden_size, self.num_heads),
                                   ("vision_width", self.vision_width, self.vision_heads),
                                   ("text_width", self.text_width, self.text_heads)):
            if value % heads:
                raise ValueError(f"PrmConfig.{name}={value} must be divisible by its head count {heads}")
        if self.hidden_size % 4:
            raise ValueError(f"PrmConfig.hidden_size={self.hidden_size} must be divisible by 4 (reward head H/4)")
        if self.image_size % self.patch_size:
            raise ValueError(f"PrmConfig.image_size={self.image_size} must be a multiple of patch_size={self.patch_size}")
        if self.text_max_len < 3:
            raise ValueError("PrmConfig.text_max_len must be >= 3 (BOS, a byte, EOS)")
        if self.seq_len > self.max_positions:
            raise ValueError(f"sequence length {self.seq_len} exceeds max_positions={self.max_positions}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"PrmConfig.dropout must be in [0, 1), got {self.dropout}")
        if not (self.sigma_base > 0 and self.sigma_min > 0 and self.k_adapt > 0):
            raise ValueError("PrmConfig.sigma_base, sigma_min and k_adapt must be > 0")
        if self.sigma_min > self.sigma_base:
            raise ValueError(f"PrmConfig.sigma_min={self.sigma_min} must be <= sigma_base={self.sigma_base}")
        if not (self.sigma_far == 0 or self.sigma_far >= self.sigma_base):
            raise ValueError(f"PrmConfig.sigma_far={self.sigma_far} must be 0 (off) or >= sigma_base={self.sigma_base}")
        if not 0.0 <= self.far_fraction <= 1.0:
            raise ValueError(f"PrmConfig.far_fraction={self.far_fraction} must be in [0, 1]")
        if self.far_losses not in ("both", "direction"):
            raise ValueError(f'PrmConfig.far_losses must be "both" or "direction", got {self.far_losses!r}')
        if self.far_losses == "direction" and self.policy_tuple_fraction > 0:
            raise ValueError('PrmConfig.far_losses "direction" marks anchor tuples only; use it with '
                             "policy_tuple_fraction = 0")
        if not 0.0 <= self.cone_tuple_fraction <= 1.0:
            raise ValueError(f"PrmConfig.cone_tuple_fraction must be in [0, 1], got {self.cone_tuple_fraction}")
        if self.cone_tuple_fraction > 0 and (self.policy_tuple_fraction > 0 or self.far_losses != "both"):
            raise ValueError("PrmConfig.cone_tuple_fraction > 0 replaces anchor tuples as policy_tuple_fraction does; "
                             'use one of the two, with far_losses = "both"')
        for name in ("cone_alpha_deg", "cone_axis_deg"):
            if not 0.0 <= getattr(self, name) <= 180.0:
                raise ValueError(f"PrmConfig.{name} must be in [0, 180] degrees, got {getattr(self, name)}")
        if self.cone_tuple_fraction > 0 and not self.policy_expansion_sigma > 0:
            raise ValueError("PrmConfig.cone_tuple_fraction needs policy_expansion_sigma > 0 (the cone's step scale)")
        if not 0.0 <= self.policy_tuple_fraction <= 1.0:
            raise ValueError(f"PrmConfig.policy_tuple_fraction must be in [0, 1], got {self.policy_tuple_fraction}")
        if self.perception not in PERCEPTIONS:
            raise ValueError(f'PrmConfig.perception must be "vit", "dp" or "locator", got {self.perception!r}')
        if self.perception == "dp" and not self.perception_config:
            raise ValueError('PrmConfig.perception = "dp" needs perception_config (the Diffusion Policy\'s config); '
                             "train-prm --perception-checkpoint DP_FOLDER fills it")
        if self.perception == "locator":
            self._check_locator_config()
        if not self.locator_absolute and self.perception != "locator":
            raise ValueError('PrmConfig.locator_absolute = False needs perception = "locator" (it drops the '
                             f"locator's absolute keypoints), got perception {self.perception!r}")
        if self.reward_form not in REWARD_FORMS:
            raise ValueError(f'PrmConfig.reward_form must be "head" or "estimate", got {self.reward_form!r}')
        if self.direction_form not in DIRECTION_FORMS:
            raise ValueError(f'PrmConfig.direction_form must be "head" or "estimate", got {self.direction_form!r}')
        if self.direction_form == "estimate" and not (self.lambda_expert > 0 or self.reward_form == "estimate"):
            raise ValueError('PrmConfig.direction_form = "estimate" needs the expert head: set lambda_expert > 0 '
                             '(or reward_form "estimate")')
        if not self.lambda_expert >= 0:
            raise ValueError(f"PrmConfig.lambda_expert must be >= 0, got {self.lambda_expert}")
        if not self.policy_expansion_sigma >= 0:
            raise ValueError(f"PrmConfig.policy_expansion_sigma must be >= 0, got {self.policy_expansion_sigma}")
        if self.num_better < 0 or self.num_worse < 0 or self.num_better + self.num_worse < 1:
            raise ValueError("PrmConfig.num_better and num_worse must be >= 0 with at least one sample in total")
        if (self.action_dim, self.state_dim, self.dir_dim) != (ACTION_DIM, STATE_DIM, POSE_DIM):
            raise ValueError(f"PrmConfig expects action_dim={ACTION_DIM}, state_dim={STATE_DIM}, dir_dim={POSE_DIM} "
                             "(docs/interfaces.md)")

    def _check_locator_config(self) -> None:
        c = self.perception_config
        if not c:
            raise ValueError('PrmConfig.perception = "locator" needs perception_config (the locator\'s config); '
                             "train-prm --perception-checkpoint LOCATOR_FOLDER fills it")
        if not isinstance(c, dict) or c.get("kind") != "locator":
            kind = c.get("kind") if isinstance(c, dict) else type(c).__name__
            raise ValueError('PrmConfig.perception = "locator" needs a locator\'s config in perception_config '
                             f'(kind "locator"), got kind {kind!r}')
        if c.get("image_size") != self.image_size:
            raise ValueError(f"PrmConfig.image_size={self.image_size} must equal the locator's image_size "
                             f"({c.get('image_size')!r}): the locator reads the PRM's frames as they come")

    # ----------------------------------------------------------------- derived
    @property
    def num_patches(self) -> int:
        return (self.image_size // self.patch_size) ** 2

    @property
    def prefix_len(self) -> int:
        """Prefix tokens: text, state, then per camera a global token and the resampler latents (perception
        "vit") or one feature token (perception "dp"), or the locator's four tokens (perception "locator"); last,
        with `proposal_context`, the proposals' summary."""
        return self.observation_len + int(self.proposal_context)

    @property
    def observation_len(self) -> int:
        """The prefix tokens that come from the observation alone."""
        if self.perception == "locator":
            return 2 + LOCATOR_PREFIX_TOKENS
        return 2 + len(CAMERAS) * (1 if self.perception == "dp" else 1 + self.resampler_latents)

    @property
    def seq_len(self) -> int:
        return self.prefix_len + 3  # + action, reward query, direction query

    @property
    def tuple_size(self) -> int:
        return 1 + self.num_better + self.num_worse

    # ----------------------------------------------------------------- presets
    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "PrmConfig":
        """`paper`: the paper's verifier table, ViT-B/16- and CLIP-text-sized frozen encoders.
        `paper_cpu`: the paper's transformer (H=384, 12 layers, 12 heads, its lr) over `small`'s encoders, trained
        with it: the paper's frozen pretrained MAE/CLIP weights cannot be had here, and encoders of their size do
        not train on 2 CPU cores. `small`: a CPU-trainable model for the simulated tasks. `tiny`: for tests."""
        presets = {
            "paper": dict(
                hidden_size=384, num_layers=12, num_heads=12, dropout=0.1,
                patch_size=16, vision_width=768, vision_layers=12, vision_heads=12, freeze_vision=True,
                text_max_len=77, text_width=512, text_layers=12, text_heads=8, text_embed_dim=512,
                freeze_text=True, lr=1e-4, batch_size=32, epochs=100,
            ),
            "paper_cpu": dict(hidden_size=384, num_layers=12, num_heads=12, dropout=0.1, lr=1e-4, batch_size=32),
            "small": dict(),
            "tiny": dict(
                hidden_size=64, num_layers=2, num_heads=4, dropout=0.0, image_size=32, patch_size=8,
                vision_width=32, vision_layers=1, vision_heads=2, resampler_latents=2, resampler_depth=1,
                resampler_dim_head=16, resampler_heads=2, text_max_len=24, text_width=32, text_layers=1,
                text_heads=2, text_embed_dim=32, batch_size=32, lr=3e-3, warmup_steps=20,
            ),
        }
        if name not in presets:
            raise ValueError(f"unknown PRM preset {name!r}; known presets: {sorted(presets)}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"unknown PrmConfig fields {unknown}; known fields: {sorted(known)}")
        values = dict(presets[name], preset_name=name)
        values.update(overrides)
        return cls(**values)
