"""Hue rotation, a training augmentation that gives colour words a continuum of colours to ground in. Pure torch.

The seen scenes have four colours, so a locator that embeds colour words from their RGB (colour grounding) learns
its word-to-pixel match from four points. Rotating a frame's hue about the grey axis by an angle theta, and each
colour word of its instruction to the table colour nearest to that word's RGB rotated the same way, makes a scene
of other colours whose words still name what they named: the match is then learned over the whole hue circle.
Greys (the table, the robot) do not change.

Shapes: images [B, 3, H, W] float in [0, 1]; rotations [B, 3, 3]; words [B, L] int64 (`modeling_locator.word_ids`).
"""

from __future__ import annotations

import math

import torch


def hue_rotations(theta: torch.Tensor) -> torch.Tensor:
    """theta [B] radians -> [B, 3, 3]: rotations of RGB about the grey axis (1, 1, 1) / sqrt(3) (Rodrigues)."""
    if theta.ndim != 1:
        raise ValueError(f"theta must have shape [B], got {tuple(theta.shape)}")
    a = 1.0 / math.sqrt(3.0)
    opts = {"dtype": theta.dtype, "device": theta.device}
    kx = torch.tensor([[0.0, -a, a], [a, 0.0, -a], [-a, a, 0.0]], **opts)  # the cross product with the axis
    kk = torch.full((3, 3), 1.0 / 3.0, **opts)  # the axis times itself
    c, s = theta.cos()[:, None, None], theta.sin()[:, None, None]
    return c * torch.eye(3, **opts) + s * kx + (1 - c) * kk


def rotate_images(images: torch.Tensor, rotations: torch.Tensor) -> torch.Tensor:
    """Each image's pixels times its rotation, clipped to [0, 1]: [B, 3, H, W], [B, 3, 3] -> [B, 3, H, W]."""
    if images.ndim != 4 or images.shape[1] != 3 or rotations.shape != (images.shape[0], 3, 3):
        raise ValueError(f"need images [B, 3, H, W] and rotations [B, 3, 3], got {tuple(images.shape)} and "
                         f"{tuple(rotations.shape)}")
    return torch.einsum("bij,bjhw->bihw", rotations.to(images.dtype), images).clamp_(0.0, 1.0)


def recolour_words(words: torch.Tensor, rotations: torch.Tensor, table_rgb: torch.Tensor,
                   word_buckets: int) -> torch.Tensor:
    """Colour word ids (word_buckets + a row of `table_rgb` [C, 3]) -> the id of the table colour nearest to that
    row's RGB rotated by the word's image rotation; other ids unchanged. [B, L], [B, 3, 3] -> [B, L]."""
    if words.ndim != 2 or rotations.shape != (words.shape[0], 3, 3):
        raise ValueError(f"need words [B, L] and rotations [B, 3, 3], got {tuple(words.shape)} and "
                         f"{tuple(rotations.shape)}")
    colour = words >= word_buckets
    if not colour.any():
        return words
    ci = (words - word_buckets).clamp(0, table_rgb.shape[0] - 1)
    rgb = torch.einsum("bij,blj->bli", rotations.to(table_rgb.dtype), table_rgb[ci]).clamp(0.0, 1.0)  # [B, L, 3]
    nearest = torch.cdist(rgb.reshape(-1, 3), table_rgb).argmin(dim=1).view_as(words)
    return torch.where(colour, word_buckets + nearest, words)
