"""The U-Net path-density model of the learned method (math doc section 5).

Architecture
------------
With depth ``D``, base channels ``C`` and ``c_k = C * 2**k``::

    input (B, 3, N1, N2)                      channels O, T, I (see encoding.py)
    down k = 0 .. D-1:  conv3x3 -> ReLU   (c_{k-1} -> c_k, c_{-1} = in_channels)
                        [keep as skip k]  -> max-pool 2x2           (resolution / 2)
    bottleneck:         conv3x3 -> ReLU   (c_{D-1} -> c_D)
    up k = D-1 .. 0:    upsample x2 -> conv3x3 -> ReLU  (c_{k+1} -> c_k)
                        concat skip k (2 c_k channels) -> conv3x3 -> ReLU (2 c_k -> c_k)
    head:               conv1x1 (c_0 -> 1)                           -> LOGITS (B, 1, N1, N2)

Every transition-down block doubles the channels and halves the resolution, every
transition-up block halves the channels (``conv`` after the concatenation) and doubles the
resolution. The paper counts ``D + 1`` up blocks; here the last (full-resolution) one is the
``up 0`` block above plus the 1x1 head, so there are as many up blocks as pooling steps and the
output has the input's resolution. ``convs_per_block`` (default 1) repeats the first conv of
every block (the classic U-Net uses 2).

The model outputs **logits**: train with :class:`torch.nn.BCEWithLogitsLoss` (numerically safe)
and use :meth:`UNet.predict` (sigmoid) for the density in ``[0, 1]``. Padding keeps every
feature map at its block's resolution, so any ``N1, N2`` divisible by ``2**D`` works.
All parameters are float32.

Memory format
-------------
Weights and feature maps are kept **channels-last** (NHWC strides; shapes stay NCHW): oneDNN's
CPU convolutions run on NHWC without reordering and no conv falls back to the slow NCHW path.
Measured on the project's 2-core machine (default config, 64x64, idle): one-problem forward
5.3-5.6 ms -> 3.7-4.1 ms with 1 thread, batch of 32 171 -> 101 ms (1 thread), and a training
step of batch 32 473 -> 272 ms (1 thread) / 306 -> 160 ms (2 threads). The input may come in
either format; the logits are returned standard-contiguous. Results equal the NCHW ones to
float32 rounding (max |difference| ~1e-7 on the logits).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Tuple

import torch
from torch import nn

__all__ = ["UNetConfig", "UNet", "check_grid", "valid_grid_sizes"]

_UPSAMPLE_MODES = ("nearest", "bilinear")


@dataclass(frozen=True)
class UNetConfig:
    """Architecture of a :class:`UNet` (everything needed to rebuild it from a state_dict).

    Attributes
    ----------
    depth : int, default 3
        Number ``D`` of transition-down blocks (2x2 max-pools); grids must be divisible by
        ``2**D``.
    base_channels : int, default 16
        Channels ``C`` of the first block; block ``k`` has ``C * 2**k``.
    in_channels : int, default 3
        Input channels (O, T, I).
    convs_per_block : int, default 1
        3x3 conv + ReLU layers before each pool (down) and after each concatenation (up).
    upsample : {"nearest", "bilinear"}, default "nearest"
        Upsampling of the transition-up blocks.

    The default (D = 3, C = 16, 1 conv per block) has 291,217 parameters (1.17 MB of float32
    weights) and is the size chosen for training on 2 CPU cores (see the README model card).
    """

    depth: int = 3
    base_channels: int = 16
    in_channels: int = 3
    convs_per_block: int = 1
    upsample: str = "nearest"

    def __post_init__(self):
        for name in ("depth", "base_channels", "in_channels", "convs_per_block"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"UNetConfig.{name} must be a positive integer, got {value!r}")
        if self.depth > 8:
            raise ValueError(f"UNetConfig.depth must be <= 8, got {self.depth}")
        if self.upsample not in _UPSAMPLE_MODES:
            raise ValueError(f"UNetConfig.upsample must be one of {_UPSAMPLE_MODES}, "
                             f"got {self.upsample!r}")

    def to_dict(self) -> dict:
        """Plain ``dict`` of the fields (JSON and ``torch.load(weights_only=True)`` safe)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "UNetConfig":
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError`` (naming them)."""
        if not isinstance(d, dict):
            raise ValueError(f"UNetConfig.from_dict needs a dict, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown UNetConfig fields {unknown}; known: {sorted(known)}")
        return cls(**d)


def valid_grid_sizes(n: int, depth: int) -> Tuple[int, int]:
    """The nearest sizes below and above ``n`` that are multiples of ``2**depth`` (>= 2**depth)."""
    m = 2 ** int(depth)
    below = max(m, (int(n) // m) * m)
    above = max(m, -(-int(n) // m) * m)
    return below, above


def check_grid(shape, depth: int) -> Tuple[int, int]:
    """Validate a grid ``(N1, N2)`` for a U-Net of ``depth``; returns it as a tuple of ints.

    Raises
    ------
    ValueError
        ``N1`` or ``N2`` is not a positive multiple of ``2**depth``; the message names the
        grid, the depth and the nearest valid sizes.
    """
    try:
        n1, n2 = (int(s) for s in shape)
    except (TypeError, ValueError):
        raise ValueError(f"grid must be a pair (N1, N2) of integers, got {shape!r}") from None
    m = 2 ** int(depth)
    bad = [(name, n) for name, n in (("N1", n1), ("N2", n2)) if n < m or n % m]
    if bad:
        hints = ", ".join(f"{name}={n} -> {' or '.join(str(v) for v in sorted(set(valid_grid_sizes(n, depth))))}"
                          for name, n in bad)
        raise ValueError(
            f"grid {n1}x{n2} does not fit a U-Net of depth {depth}: N1 and N2 must be multiples "
            f"of 2**{depth} = {m} (nearest valid sizes: {hints}); change the grid or the depth"
        )
    return n1, n2


def _conv_relu(c_in: int, c_out: int, n: int) -> nn.Sequential:
    layers = []
    for k in range(n):
        layers += [nn.Conv2d(c_in if k == 0 else c_out, c_out, 3, padding=1), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class _Up(nn.Module):
    """Transition-up block: upsample x2, conv (c_in -> c_out), concat skip, conv (2 c_out -> c_out)."""

    def __init__(self, c_in: int, c_out: int, convs: int, mode: str):
        super().__init__()
        self.mode = mode
        self.up_conv = _conv_relu(c_in, c_out, 1)
        self.merge = _conv_relu(2 * c_out, c_out, convs)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        if self.mode == "nearest":
            x = nn.functional.interpolate(x, scale_factor=2.0, mode="nearest")
        else:
            x = nn.functional.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
        x = self.up_conv(x)
        return self.merge(torch.cat([x, skip], dim=1))


class UNet(nn.Module):
    """U-Net mapping the O/T/I image of a problem to the logits of the path density.

    Parameters
    ----------
    config : UNetConfig, optional
        Architecture (default :class:`UNetConfig()`).
    **kwargs
        Alternatively the :class:`UNetConfig` fields (``UNet(depth=2, base_channels=8)``).

    Shapes
    ------
    ``forward``: input ``(B, in_channels, N1, N2)`` float32 with ``N1, N2`` multiples of
    ``2**depth``; output ``(B, 1, N1, N2)`` float32 logits (``sigmoid`` gives the density).
    """

    def __init__(self, config: UNetConfig = None, **kwargs):
        super().__init__()
        if config is None:
            config = UNetConfig(**kwargs)
        elif kwargs:
            raise ValueError("pass either a UNetConfig or its fields as keywords, not both")
        if not isinstance(config, UNetConfig):
            raise TypeError(f"config must be a UNetConfig, got {type(config).__name__}")
        self.config = config
        D, C = config.depth, config.base_channels
        ch = [C * 2 ** k for k in range(D + 1)]
        self.down = nn.ModuleList(
            [_conv_relu(config.in_channels if k == 0 else ch[k - 1], ch[k], config.convs_per_block)
             for k in range(D)]
        )
        self.pool = nn.MaxPool2d(2)
        self.bottleneck = _conv_relu(ch[D - 1], ch[D], 1)
        # up[k] maps resolution level k+1 -> k; applied for k = D-1 .. 0.
        self.up = nn.ModuleList(
            [_Up(ch[k + 1], ch[k], config.convs_per_block, config.upsample) for k in range(D)]
        )
        self.head = nn.Conv2d(ch[0], 1, 1)
        self.to(memory_format=torch.channels_last)

    @property
    def num_params(self) -> int:
        """Number of parameters, ``sum(p.numel() for p in self.parameters())``."""
        return sum(p.numel() for p in self.parameters())

    def check_input(self, x: torch.Tensor) -> None:
        """Raise ``ValueError`` when ``x`` is not ``(B, in_channels, N1, N2)`` with a valid grid."""
        c = self.config.in_channels
        if x.dim() != 4:
            raise ValueError(f"UNet input must have shape (B, {c}, N1, N2), got {tuple(x.shape)}")
        if x.shape[1] != c:
            raise ValueError(
                f"UNet input has {x.shape[1]} channels, the model expects {c} (O, T, I); "
                f"got shape {tuple(x.shape)}"
            )
        check_grid(x.shape[2:], self.config.depth)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(B, 1, N1, N2)`` of the input ``(B, in_channels, N1, N2)``."""
        self.check_input(x)
        x = x.contiguous(memory_format=torch.channels_last)
        skips = []
        for block in self.down:
            x = block(x)
            skips.append(x)
            x = self.pool(x)
        x = self.bottleneck(x)
        for k in reversed(range(len(self.up))):
            x = self.up[k](x, skips[k])
        return self.head(x).contiguous()

    def predict(self, x: torch.Tensor) -> torch.Tensor:
        """Density ``sigmoid(forward(x))`` in ``[0, 1]``, shape ``(B, 1, N1, N2)`` (no grad)."""
        with torch.inference_mode():
            return torch.sigmoid(self.forward(x))

    def extra_repr(self) -> str:
        return f"config={self.config}, num_params={self.num_params}"
