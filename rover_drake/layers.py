"""torch building blocks shared by the Diffusion Policy and the PRM (below both in the layers): a pre-LN
transformer block and the byte tokenizer."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class EncoderBlock(nn.Module):
    """Pre-LN transformer block (bidirectional or causal) for the encoders."""

    def __init__(self, width: int, heads: int, mlp_ratio: int = 4, dropout: float = 0.0, causal: bool = False):
        super().__init__()
        self.heads, self.causal, self.dropout = heads, causal, dropout
        self.ln_1 = nn.LayerNorm(width)
        self.qkv = nn.Linear(width, 3 * width)
        self.proj = nn.Linear(width, width)
        self.ln_2 = nn.LayerNorm(width)
        self.mlp = nn.Sequential(nn.Linear(width, mlp_ratio * width), nn.GELU(), nn.Linear(mlp_ratio * width, width))
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, keep: torch.Tensor | None = None) -> torch.Tensor:
        """x [B, L, W]; `keep` [B, L] bool: the keys to attend to (padding masked out), bidirectional only."""
        b, n, c = x.shape
        if keep is not None and self.causal:
            raise ValueError("EncoderBlock: a key mask is for bidirectional blocks; a causal block reads up to EOS")
        q, k, v = self.qkv(self.ln_1(x)).view(b, n, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)
        mask = None if keep is None else keep[:, None, None, :]
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, is_causal=self.causal,
                                           dropout_p=self.dropout if self.training else 0.0)
        x = x + self.drop(self.proj(a.transpose(1, 2).reshape(b, n, c)))
        return x + self.drop(self.mlp(self.ln_2(x)))


class ByteTokenizer:
    """Deterministic byte-level tokenizer: [BOS] + UTF-8 bytes + [EOS], padded to `max_len`.

    No vocabulary file is needed (nothing to download); long instructions are truncated before EOS.
    """

    BOS, EOS, PAD = 256, 257, 258
    vocab_size = 259

    def __init__(self, max_len: int):
        self.max_len = max_len

    def __call__(self, texts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
        """Return `(ids[B, max_len] int64, eos_index[B] int64)`."""
        ids = torch.full((len(texts), self.max_len), self.PAD, dtype=torch.long)
        eos = torch.empty(len(texts), dtype=torch.long)
        for i, text in enumerate(texts):
            if not isinstance(text, str):
                raise ValueError(f"instruction must be a str, got {type(text).__name__}")
            body = list(text.encode("utf-8"))[: self.max_len - 2]
            row = [self.BOS, *body, self.EOS]
            ids[i, : len(row)] = torch.tensor(row)
            eos[i] = len(row) - 1
        return ids, eos
