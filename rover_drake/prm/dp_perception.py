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
import torch.nn.functional as F
from torch import nn

from rover_drake.interfaces import CAMERAS

from .encoders import IMAGE_MEAN, IMAGE_STD, freeze_module


class DpPerception(nn.Module):
    """`forward(images [B, cams, 3, S, S] (PRM-normalized), instructions) -> [B, cams, F]`, F = `width`."""

    def __init__(self, dp_config: dict[str, Any]):
        super().__init__()
        from rover_drake.policies.diffusion.configuration_diffusion import DiffusionConfig
        from rover_drake.policies.diffusion.modeling_diffusion import InstructionEncoder, ResNet18Encoder

        if not dp_config:
            raise ValueError('PrmConfig.perception = "dp" needs perception_config: the Diffusion Policy\'s config '
                             "(train-prm --perception-checkpoint DP_FOLDER fills it)")
        cfg = DiffusionConfig.from_dict(dict(dp_config))
        self.image_size = cfg.image_size
        self.width = cfg.image_feature_dim
        self.encoders = nn.ModuleDict({cam: ResNet18Encoder(cfg) for cam in CAMERAS})
        self.text = InstructionEncoder(cfg)
        self.film = bool(cfg.image_film)
        self.encoders.to(memory_format=torch.channels_last)
        self.register_buffer("prm_mean", torch.tensor(IMAGE_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("prm_std", torch.tensor(IMAGE_STD).view(1, 3, 1, 1), persistent=False)
        freeze_module(self)

    def load_policy_weights(self, folder: str | Path) -> None:
        """Copy the encoders and the instruction encoder of a Diffusion Policy checkpoint folder."""
        from rover_drake.policies.diffusion.modeling_diffusion import DiffusionModel

        dp = DiffusionModel.from_pretrained(folder, device="cpu")
        self.encoders.load_state_dict(dp.encoders.state_dict())
        self.text.load_state_dict(dp.text.state_dict())
        freeze_module(self)

    def dp_pixels(self, images: torch.Tensor) -> torch.Tensor:
        """PRM-normalized [M, 3, S, S] -> the DP's input [M, 3, s, s] in [-1, 1]: back to uint8 values, area
        resize, rounded, exactly as the DP's `resize_images` prepares its own inputs."""
        x = (images.float() * self.prm_std + self.prm_mean).mul_(255.0).round_()
        if x.shape[-1] != self.image_size or x.shape[-2] != self.image_size:
            x = F.interpolate(x, size=(self.image_size, self.image_size), mode="area").round_()
        return x.clamp_(0, 255).div_(127.5).sub_(1.0)

    @torch.no_grad()
    def forward(self, images: torch.Tensor, instructions: Sequence[str]) -> torch.Tensor:
        b, cams = images.shape[:2]
        if cams != len(CAMERAS) or len(instructions) != b:
            raise ValueError(f"DpPerception needs images [B, {len(CAMERAS)}, 3, S, S] and B instructions, got "
                             f"{tuple(images.shape)} and {len(instructions)}")
        dt = next(self.parameters()).dtype
        text = self.text(list(instructions)) if self.film else None
        feats = []
        for i, cam in enumerate(CAMERAS):
            x = self.dp_pixels(images[:, i]).to(dt).contiguous(memory_format=torch.channels_last)
            feats.append(self.encoders[cam](x, None if text is None else text.to(dt)))
        return torch.stack(feats, dim=1)
