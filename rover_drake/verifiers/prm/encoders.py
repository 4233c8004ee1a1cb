"""Vision and text encoders of the PRM, and the hook that swaps in user weights (MAE, CLIP).

Nothing is downloaded. The built-in encoders are randomly initialised; the `paper` preset sizes them like
ViT-B/16 and the CLIP text transformer, frozen, so that its cost is faithful. A user holding local weights can
load them with `load_encoder_weights` (a safetensors file whose names match the module) or replace the module
with any `torch.nn.Module` that follows the same call protocol (see `VisionEncoder` / `TextEncoder`).
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
from torch import nn

from rover_drake.layers import ByteTokenizer, EncoderBlock  # noqa: F401  (re-exported)

# ImageNet statistics, as MAE and CLIP-style encoders expect.
IMAGE_MEAN = (0.485, 0.456, 0.406)
IMAGE_STD = (0.229, 0.224, 0.225)


class VisionEncoder(nn.Module):
    """A ViT: `forward(images[B,3,S,S] float, normalised) -> (global[B,D], patches[B,N,D])`.

    The global token is the CLS output, the patch tokens go on to the Perceiver Resampler. Replacement modules
    must follow the same protocol and expose `width` (D).
    """

    def __init__(self, image_size: int, patch_size: int, width: int, layers: int, heads: int):
        super().__init__()
        self.width = width
        self.image_size = image_size
        n = (image_size // patch_size) ** 2
        self.patch_embed = nn.Conv2d(3, width, kernel_size=patch_size, stride=patch_size)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, width))
        self.pos_embed = nn.Parameter(torch.randn(1, n + 1, width) * 0.02)
        self.blocks = nn.ModuleList(EncoderBlock(width, heads) for _ in range(layers))
        self.norm = nn.LayerNorm(width)
        nn.init.normal_(self.cls_token, std=0.02)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.patch_embed(images).flatten(2).transpose(1, 2)
        x = torch.cat([self.cls_token.expand(x.shape[0], -1, -1), x], dim=1) + self.pos_embed
        for block in self.blocks:
            x = block(x)
        x = self.norm(x)
        return x[:, 0], x[:, 1:]


class TextEncoder(nn.Module):
    """CLIP-text-style causal transformer: `forward(ids[B,L], eos[B]) -> [B, embed_dim]` (the EOS token).

    The causal mask makes the EOS feature independent of the padding after it.
    """

    def __init__(self, max_len: int, width: int, layers: int, heads: int, embed_dim: int):
        super().__init__()
        self.width = embed_dim
        self.token_embedding = nn.Embedding(ByteTokenizer.vocab_size, width)
        self.positional_embedding = nn.Parameter(torch.randn(max_len, width) * 0.01)
        self.blocks = nn.ModuleList(EncoderBlock(width, heads, causal=True) for _ in range(layers))
        self.ln_final = nn.LayerNorm(width)
        self.text_projection = nn.Parameter(torch.randn(width, embed_dim) / math.sqrt(width))

    def forward(self, ids: torch.Tensor, eos: torch.Tensor) -> torch.Tensor:
        x = self.token_embedding(ids) + self.positional_embedding[: ids.shape[1]]
        for block in self.blocks:
            x = block(x)
        x = self.ln_final(x)
        return x[torch.arange(x.shape[0], device=x.device), eos] @ self.text_projection


def load_encoder_weights(module: nn.Module, source: str | Path | dict, freeze: bool = True) -> nn.Module:
    """Load local weights into an encoder (strict names and shapes), optionally freezing it.

    `source`: a `.safetensors` file (read without unpickling) or a state dict. Mismatched names or shapes raise
    ValueError listing them, so a converted MAE/CLIP file can be checked against this module's layout.
    """
    if isinstance(source, (str, Path)):
        from safetensors.torch import load_file

        path = Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"encoder weights not found: {path} (expected a .safetensors file)")
        try:
            state = load_file(str(path))
        except Exception as exc:  # safetensors raises its own error types
            raise ValueError(f"cannot read encoder weights {path}: {exc}") from exc
    elif isinstance(source, dict):
        state = source
    else:
        raise ValueError(f"encoder weights must be a .safetensors path or a state dict, got {type(source).__name__}")
    own = module.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    bad = sorted(k for k in set(own) & set(state) if tuple(own[k].shape) != tuple(state[k].shape))
    if missing or unexpected or bad:
        raise ValueError(
            f"encoder weights do not match {type(module).__name__}: missing {missing[:5]}, "
            f"unexpected {unexpected[:5]}, wrong shapes {bad[:5]}"
        )
    module.load_state_dict(state)
    if freeze:
        freeze_module(module)
    return module


def freeze_module(module: nn.Module) -> None:
    """Stop gradients through a module; the model keeps frozen encoders in eval mode while training."""
    for p in module.parameters():
        p.requires_grad_(False)
    module.eval()
