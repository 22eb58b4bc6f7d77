"""UPerNet decoder, SwinDRNet `UPerHead` with num_classes=1 (docs/design.md#upernet-decoder)."""
from __future__ import annotations

from typing import List, Sequence, Tuple

import torch
import torch.nn as nn
import torch.nn.functional as F


def resize(x: torch.Tensor, size) -> torch.Tensor:
    """Bilinear, align_corners=False, explicit output size (docs/design.md#numerical-conventions)."""
    return F.interpolate(x, size=tuple(int(s) for s in size), mode="bilinear", align_corners=False)


class ConvModule(nn.Module):
    """mmcv ConvModule: Conv2d(bias=False) -> BatchNorm2d -> ReLU."""

    def __init__(self, cin: int, cout: int, k: int, padding: int = 0):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, k, padding=padding, bias=False)
        self.bn = nn.BatchNorm2d(cout)
        self.activate = nn.ReLU()

    def forward(self, x):
        return self.activate(self.bn(self.conv(x)))


class UPerHead(nn.Module):
    """`decode_head_depth_restoration`: PPM on P3 + FPN, returns (F_dec, D0)."""

    def __init__(self, in_channels: Sequence[int], channels: int = 512,
                 pool_scales: Sequence[int] = (1, 2, 3, 6), dropout_ratio: float = 0.1):
        super().__init__()
        in_channels = list(in_channels)
        c_last = in_channels[-1]
        self.psp_modules = nn.ModuleList([
            nn.Sequential(nn.AdaptiveAvgPool2d(s), ConvModule(c_last, channels, 1))
            for s in pool_scales])
        self.bottleneck = ConvModule(c_last + len(pool_scales) * channels, channels, 3, padding=1)
        self.lateral_convs = nn.ModuleList([ConvModule(c, channels, 1) for c in in_channels[:-1]])
        self.fpn_convs = nn.ModuleList([ConvModule(channels, channels, 3, padding=1)
                                        for _ in in_channels[:-1]])
        self.fpn_bottleneck = ConvModule(len(in_channels) * channels, channels, 3, padding=1)
        self.dropout = nn.Dropout2d(dropout_ratio)
        self.conv_seg = nn.Conv2d(channels, 1, 1)
        nn.init.normal_(self.conv_seg.weight, 0, 0.01)
        nn.init.zeros_(self.conv_seg.bias)

    def psp_forward(self, x: torch.Tensor) -> torch.Tensor:
        outs = [x] + [resize(m(x), x.shape[2:]) for m in self.psp_modules]
        return self.bottleneck(torch.cat(outs, 1))

    def forward(self, P: List[torch.Tensor], out_size: Tuple[int, int]):
        laterals = [conv(P[i]) for i, conv in enumerate(self.lateral_convs)]
        laterals.append(self.psp_forward(P[-1]))
        for i in range(len(laterals) - 1, 0, -1):          # top-down, in place
            laterals[i - 1] = laterals[i - 1] + resize(laterals[i], laterals[i - 1].shape[2:])
        outs = [self.fpn_convs[i](laterals[i]) for i in range(len(laterals) - 1)]
        outs.append(laterals[-1])
        size0 = outs[0].shape[2:]
        outs = [outs[0]] + [resize(o, size0) for o in outs[1:]]
        F_dec = self.fpn_bottleneck(torch.cat(outs, 1))
        D0 = resize(self.conv_seg(self.dropout(F_dec)), out_size)
        return F_dec, D0
