"""The 1-D U-Net's inference kernels in time-major layout: activations `[B, T, C]` instead of PyTorch's `[B, C, T]`
(the default at inference: `DiffusionPolicy(time_major=True)`; `time_major=False` runs PyTorch's own layers).

At inference the U-Net runs at B = N proposals (8) and T <= 16, where oneDNN's conv1d spends most of its time on
per-call overhead (12-35 GFLOP/s on one AVX-512 core, against 60 for a plain GEMM). In time-major layout a
convolution is one im2col copy and one GEMM whose output is already the next layer's input, the actions
`[B, Tp, Da]` enter and leave without a transpose, and the FiLM terms broadcast over T. The same weights, the same
math: `ConditionalUnet1D.forward_time_major` agrees with `forward` to float rounding (tests/policies). Training
keeps the standard layout: at training batches (64 windows x noise draws) oneDNN's backward is the faster one
(measured 208 against 321 ms per step of the `tiny` U-Net at batch 320).

Packed weights (the GEMM's right-hand side) are cached on the module and rebuilt when the parameter changes
(its storage or its version counter, which every in-place update such as an optimizer step or `load_state_dict`
bumps).
"""

from __future__ import annotations

import weakref

import torch
import torch.nn.functional as F
from torch import nn

_PACKED = "_time_major_packed"


def _packed(module: nn.Module, pack) -> torch.Tensor:
    """`pack(module.weight)`, cached until the weight is replaced or modified in place; with autograd recording,
    packed afresh (differentiable, so gradients reach the weight)."""
    w = module.weight
    if torch.is_grad_enabled() and w.requires_grad:
        return pack(w)
    key = (w.data_ptr(), w._version, w.shape, w.dtype, w.device)
    cached = module.__dict__.get(_PACKED)
    if cached is None or cached[0]() is not w or cached[1] != key:
        with torch.no_grad():
            cached = (weakref.ref(w), key, pack(w.detach()).contiguous())
        module.__dict__[_PACKED] = cached
    return cached[2]


def conv1d(conv: nn.Conv1d, h: torch.Tensor) -> torch.Tensor:
    """`conv` applied to `h [B, T, C]` -> `[B, T_out, C_out]` (zero padding, any stride; no dilation or groups)."""
    if conv.groups != 1 or conv.dilation[0] != 1 or conv.padding_mode != "zeros" or isinstance(conv.padding, str):
        raise ValueError(f"time-major conv1d supports zero padding, dilation 1 and groups 1; got {conv}")
    c_out, c_in, k = conv.weight.shape
    w = _packed(conv, lambda w: w.permute(2, 1, 0).reshape(k * c_in, c_out))  # [k*C, Co], rows (tap, channel)
    b, t = h.shape[:2]
    if k == 1 and conv.stride[0] == 1 and conv.padding[0] == 0:
        cols, t_out = h.reshape(b * t, c_in), t
    else:
        p, s = conv.padding[0], conv.stride[0]
        taps = (F.pad(h, (0, 0, p, p)) if p else h).unfold(1, k, s)  # [B, T_out, C, k]
        t_out = taps.shape[1]
        cols = taps.transpose(2, 3).reshape(b * t_out, k * c_in)
    out = torch.addmm(conv.bias, cols, w) if conv.bias is not None else cols @ w
    return out.view(b, t_out, c_out)


def conv_transpose1d(conv: nn.ConvTranspose1d, h: torch.Tensor) -> torch.Tensor:
    """`conv` applied to `h [B, T, C]` -> `[B, T_out, C_out]`: one GEMM to every tap's contribution, then k strided
    adds (no output padding, dilation 1, groups 1)."""
    if conv.groups != 1 or conv.dilation[0] != 1 or conv.output_padding[0] != 0:
        raise ValueError(f"time-major conv_transpose1d supports dilation 1, groups 1, no output padding; got {conv}")
    c_in, c_out, k = conv.weight.shape
    s, p = conv.stride[0], conv.padding[0]
    w = _packed(conv, lambda w: w.permute(0, 2, 1).reshape(c_in, k * c_out))  # [C, k*Co], columns (tap, channel)
    b, t = h.shape[:2]
    z = (h.reshape(b * t, c_in) @ w).view(b, t, k, c_out)
    full = h.new_zeros(b, (t - 1) * s + k, c_out)
    for j in range(k):  # input step i, tap j lands at output step i * s + j
        full[:, j:j + (t - 1) * s + 1:s] += z[:, :, j]
    out = full[:, p:full.shape[1] - p]
    return out + conv.bias if conv.bias is not None else out


def group_norm(norm: nn.GroupNorm, h: torch.Tensor) -> torch.Tensor:
    """`norm` over `h [B, T, C]` -> `[B, T, C]` (contiguous). PyTorch's kernel on the transposed view is 2-4x faster
    here than the statistics computed in time-major layout (a strided reduction)."""
    out = F.group_norm(h.transpose(1, 2), norm.num_groups, norm.weight, norm.bias, norm.eps)
    return out.transpose(1, 2).contiguous()
