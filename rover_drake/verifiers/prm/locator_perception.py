"""A trained locator as the PRM's frozen perception (`PrmConfig.perception = "locator"`).

The PRM's own ViT, trained with its ranking loss on 2 cores, and a Diffusion Policy's encoders both place the
named object poorly at positions they never trained on; the locator (`verifiers/locator/`) was built to: its two
spatial-softmax keypoints become table x, y through the camera's known pose. Here it is frozen, as the paper's
encoders are, and its weights are saved inside the PRM checkpoint, so that the PRM loads on its own. The PRM's
transformer then learns the reward and the direction from what the locator sees; no rule of the locator's runs.

Per observation, four feature vectors, each projected to one prefix token by the PRM:

- geometry [GEOMETRY_DIM]: the object's and its place's table x, y (metres); their offsets from the tool, and the
  place's from the object (decimetres); each keypoint's attention spread (its standard deviation in frame
  pixels / 10: a confidence);
- object, place [width]: the locator's last feature map pooled under each keypoint's attention;
- estimates [6 * tasks]: the locator head's expert-action estimate under each task it knows (the PRM is not told
  the task; its text token is).

The locator reads the overhead frame (its `camera`) and its own word ids of the instruction. With
`PrmConfig.locator_absolute = False` the PRM zeroes the keypoints' absolute x, y (the first `ABSOLUTE_DIM` entries
of geometry) and the tool's in its state token.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import torch
from torch import nn

from rover_drake.interfaces import CAMERAS, POSE_DIM
from rover_drake.verifiers.locator.configuration_locator import LocatorConfig
from rover_drake.verifiers.locator.modeling_locator import POINTS, LocatorVerifier, word_ids

from .encoders import freeze_module

ABSOLUTE_DIM = 2 * len(POINTS)  # geometry's first entries: the keypoints' table x, y
GEOMETRY_DIM = 2 * ABSOLUTE_DIM + 2 + len(POINTS)  # absolute x, y; offsets from the tool; place - object; spread
LOCATOR_TOKENS = ("geometry", *POINTS, "estimates")  # the prefix tokens, in order
DM = 10.0  # offsets in decimetres, as the locator's head reads them


class LocatorPerception(nn.Module):
    """`forward(images [B, cams, S, S, 3] uint8, instructions, state [B, 8]) -> (geometry [B, GEOMETRY_DIM],
    pooled [B, 2, width], estimates [B, 6 * tasks])`, all float32.

    It always computes in fp32, also inside the PRM's low-precision twin: a bf16 locator moves a table point by up
    to a centimetre, as much as the errors the PRM must rank by."""

    def __init__(self, locator_config: dict[str, Any]):
        super().__init__()
        if not locator_config:
            raise ValueError('PrmConfig.perception = "locator" needs perception_config: the locator\'s config '
                             "(train-prm --perception-checkpoint LOCATOR_FOLDER fills it)")
        cfg = LocatorConfig.from_dict(dict(locator_config))
        if cfg.camera not in CAMERAS:
            raise ValueError(f"the locator reads camera {cfg.camera!r}; the PRM's cameras are {CAMERAS}")
        self.locator_config = cfg
        self.camera = CAMERAS.index(cfg.camera)
        self.width = cfg.width
        self.estimates_dim = POSE_DIM * len(cfg.tasks)
        self.absolute_dim = ABSOLUTE_DIM
        self.verifier = LocatorVerifier(cfg)
        freeze_module(self)

    def _apply(self, fn, recurse: bool = True):
        # device moves apply; dtype casts do not (see the class docstring)
        def keep_fp32(t: torch.Tensor) -> torch.Tensor:
            out = fn(t)
            return t.to(out.device) if t.is_floating_point() and out.dtype != t.dtype else out

        return super()._apply(keep_fp32, recurse)

    def load_locator_weights(self, folder: str | Path) -> None:
        """Copy the weights of a locator checkpoint folder; its config must build this locator."""
        src = LocatorVerifier.from_pretrained(folder, device="cpu")
        mine, theirs = self.locator_config.to_dict(), src.config.to_dict()
        differ = sorted(k for k in mine if k not in ("gain", "agree_cos", "min_move", "sigma_base")
                        and mine[k] != theirs.get(k))
        if differ:
            raise ValueError(f"the locator in {folder} differs from this PRM's perception_config in {differ}")
        self.verifier.load_state_dict(src.state_dict())  # requires_grad stays False

    @torch.no_grad()
    def forward(self, images: torch.Tensor, instructions: Sequence[str],
                state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        b = images.shape[0]
        if images.ndim != 5 or images.shape[1] != len(CAMERAS) or len(instructions) != b or state.shape[0] != b:
            raise ValueError(f"LocatorPerception needs uint8 images [B, {len(CAMERAS)}, S, S, 3], B instructions and "
                             f"states [B, 8]; got {tuple(images.shape)}, {len(instructions)} and {tuple(state.shape)}")
        loc = self.verifier.loc
        dev = loc.grid.device
        image = images[:, self.camera].to(dev).permute(0, 3, 1, 2).float().div_(255.0)
        words = torch.tensor([word_ids(t, self.locator_config) for t in instructions], device=dev)
        pts, logatt, feats = loc.features(image, words)  # [B, 2, 2], [B, 2, hw], [B, width, hw]
        att = logatt.exp()
        pooled = att @ feats.transpose(1, 2)  # [B, 2, width]
        mean_uv = att @ loc.grid
        var = (att * ((loc.grid[None, None] - mean_uv[:, :, None]) ** 2).sum(-1)).sum(-1)
        spread = var.clamp(min=0).sqrt() / DM  # [B, 2]: grid pixels / 10
        tool = state[:, None, :2].float().to(dev)
        geometry = torch.cat([pts.flatten(1), ((pts - tool) * DM).flatten(1), (pts[:, 1] - pts[:, 0]) * DM, spread],
                             dim=1)
        s = state.float().to(dev)
        est = [self.verifier.head(s, pts, torch.full((b,), i, device=dev, dtype=torch.long))
               for i in range(len(self.locator_config.tasks))]
        return geometry, pooled, torch.cat(est, dim=1)

    @staticmethod
    def config_of(folder: str | Path) -> dict[str, Any]:
        """The locator config (dict) of a checkpoint folder, for `PrmConfig.perception_config`."""
        return LocatorConfig.load(Path(folder) / "config.json").to_dict()
