"""A Diffusion Policy's image encoders as the PRM's frozen perception (`PrmConfig.perception = "dp"`).

The paper's verifier sees through frozen pretrained encoders (MAE, CLIP). None can be downloaded here, and the
PRM's own small ViT, trained with its ranking loss on 2 cores, locates the expert's action far less precisely
than the base policy does (see the PRM card). These are the best encoders this project has: the per-camera
ResNet-18-topology encoders of a trained Diffusion Policy, FiLM-conditioned on the instruction by its own
instruction encoder. They stay frozen, as the paper's do, and their weights are saved inside the PRM checkpoint,
so it loads on its own.

Per camera one feature vector [F] (the DP's spatial-softmax keypoints through its linear) becomes one prefix token.
The DP sees the current frame only here (its second history frame is the policy's business).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import torch
from torch import nn

from rover_drake.interfaces import CAMERAS
from rover_drake.policies.diffusion.configuration_diffusion import DiffusionConfig
from rover_drake.policies.diffusion.modeling_diffusion import (DiffusionModel, InstructionEncoder, ResNet18Encoder,
                                                               prepare_images)

from .encoders import freeze_module


class DpPerception(nn.Module):
    """`forward(images [B, cams, S, S, 3] uint8, instructions) -> [B, cams, F]`, F = `width`."""

    def __init__(self, dp_config: dict[str, Any]):
        super().__init__()
        if not dp_config:
            raise ValueError('PrmConfig.perception = "dp" needs perception_config: the Diffusion Policy\'s config '
                             "(train-prm --perception-checkpoint DP_FOLDER fills it)")
        cfg = DiffusionConfig.from_dict(dict(dp_config))
        self.dp_config = cfg  # its image preprocessing (crop, resize)
        self.width = cfg.image_feature_dim
        self.encoders = nn.ModuleDict({cam: ResNet18Encoder(cfg) for cam in CAMERAS})
        self.text = InstructionEncoder(cfg)
        self.film = bool(cfg.image_film)
        self.encoders.to(memory_format=torch.channels_last)
        freeze_module(self)

    def load_policy_weights(self, folder: str | Path) -> None:
        """Copy the encoders and the instruction encoder of a Diffusion Policy checkpoint folder."""
        dp = DiffusionModel.from_pretrained(folder, device="cpu")
        self.encoders.load_state_dict(dp.encoders.state_dict())
        self.text.load_state_dict(dp.text.state_dict())  # requires_grad stays False

    @torch.no_grad()
    def forward(self, images: torch.Tensor, instructions: Sequence[str]) -> torch.Tensor:
        b, cams = images.shape[:2]
        if cams != len(CAMERAS) or len(instructions) != b:
            raise ValueError(f"DpPerception needs uint8 images [B, {len(CAMERAS)}, S, S, 3] and B instructions, "
                             f"got {tuple(images.shape)} and {len(instructions)}")
        dt = next(self.parameters()).dtype
        text = self.text(list(instructions)) if self.film else None
        feats = []
        for i, cam in enumerate(CAMERAS):
            # the DP's own preprocessing: its crop and area resize of the uint8 image, then [-1, 1]
            x = prepare_images(images[:, i], cam, self.dp_config).permute(0, 3, 1, 2).float().div_(127.5).sub_(1.0)
            x = x.to(dt).contiguous(memory_format=torch.channels_last)
            feats.append(self.encoders[cam](x, None if text is None else text.to(dt)))
        return torch.stack(feats, dim=1)
