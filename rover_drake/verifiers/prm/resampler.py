"""Perceiver Resampler (Flamingo-style): compresses a camera's patch tokens into a few learned latents."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class _LatentCrossAttention(nn.Module):
    """Latents attend to [patch tokens; latents] (keys include the latents themselves, as in Flamingo)."""

    def __init__(self, dim: int, dim_head: int, heads: int):
        super().__init__()
        inner = dim_head * heads
        self.heads, self.dim_head = heads, dim_head
        self.norm_media = nn.LayerNorm(dim)
        self.norm_latents = nn.LayerNorm(dim)
        self.to_q = nn.Linear(dim, inner, bias=False)
        self.to_kv = nn.Linear(dim, 2 * inner, bias=False)
        self.to_out = nn.Linear(inner, dim, bias=False)

    def forward(self, media: torch.Tensor, latents: torch.Tensor) -> torch.Tensor:
        b, n, _ = latents.shape
        media, latents = self.norm_media(media), self.norm_latents(latents)
        q = self.to_q(latents).view(b, n, self.heads, self.dim_head).transpose(1, 2)
        kv = self.to_kv(torch.cat([media, latents], dim=1))
        k, v = kv.view(b, -1, 2, self.heads, self.dim_head).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(q, k, v)
        return self.to_out(out.transpose(1, 2).reshape(b, n, -1))


class PerceiverResampler(nn.Module):
    """`forward(tokens[B, N, D]) -> latents[B, num_latents, D]`; depth x (cross-attention + FFN), final LN."""

    def __init__(self, dim: int, depth: int = 3, dim_head: int = 128, heads: int = 4, num_latents: int = 9,
                 ff_mult: int = 4):
        super().__init__()
        self.latents = nn.Parameter(torch.randn(num_latents, dim) * 0.02)
        self.layers = nn.ModuleList(
            nn.ModuleList([
                _LatentCrossAttention(dim, dim_head, heads),
                nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, ff_mult * dim, bias=False), nn.GELU(),
                              nn.Linear(ff_mult * dim, dim, bias=False)),
            ])
            for _ in range(depth)
        )
        self.norm = nn.LayerNorm(dim)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        latents = self.latents.unsqueeze(0).expand(tokens.shape[0], -1, -1)
        for attn, ff in self.layers:
            latents = latents + attn(tokens, latents)
            latents = latents + ff(latents)
        return self.norm(latents)
