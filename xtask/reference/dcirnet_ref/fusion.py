"""Cross-modal fusion module CMFM (paper eqs. 1-5; docs/design.md#cross-modal-fusion).

Eqs. 1-4 are DEYOLO's DEPA spatial gating, eq. 5 is CMX's ChannelEmbed.
"""
from __future__ import annotations

import torch
import torch.nn as nn


class CBS(nn.Module):
    """ultralytics `Conv`: Conv2d(k, pad k//2, bias=False) -> BatchNorm2d -> SiLU."""

    def __init__(self, cin: int, cout: int, k: int):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, k, stride=1, padding=k // 2, bias=False)
        self.bn = nn.BatchNorm2d(cout)
        self.act = nn.SiLU()

    def forward(self, x):
        return self.act(self.bn(self.conv(x)))


class ChannelEmbed(nn.Module):
    """CMX ChannelEmbed with reduction 1 (eq. 5).

    mode "concat": input X = cat[R', D'] (2C), skip = `residual` Conv1x1 2C->C (no bias).
    mode "sum":    input X = R' + D' (C), identity skip, no `residual` weight (the fallback reading).
    """

    def __init__(self, channels: int, mode: str = "concat"):
        super().__init__()
        self.mode = mode
        C = channels
        cin = 2 * C if mode == "concat" else C
        if mode == "concat":
            self.residual = nn.Conv2d(cin, C, 1, bias=False)
        self.channel_embed = nn.Sequential(
            nn.Conv2d(cin, C, 1, bias=True),                          # .0
            nn.Conv2d(C, C, 3, padding=1, groups=C, bias=True),       # .1 depthwise
            nn.ReLU(),                                                # .2
            nn.Conv2d(C, C, 1, bias=True),                            # .3
            nn.BatchNorm2d(C),                                        # .4
        )
        self.norm = nn.BatchNorm2d(C)

    def forward(self, x):
        res = self.residual(x) if self.mode == "concat" else x
        return self.norm(res + self.channel_embed(x))


def spatial_softmax(x: torch.Tensor) -> torch.Tensor:
    """Softmax over the h*w positions of each (batch, channel) map (the literal reading of eq. 3)."""
    B, C, H, W = x.shape
    return x.reshape(B, C, H * W).softmax(dim=-1).reshape(B, C, H, W)


class CrossModalFusion(nn.Module):
    """fusion_i: R = F_rgb^i, D = F_dep^i  ->  P_i  (all [B, C, h, w])."""

    def __init__(self, channels: int, gate: str = "sigmoid", mode: str = "concat"):
        super().__init__()
        C = channels
        self.gate_kind = gate
        self.mode = mode
        # eq. 1: global multimodal weight
        self.proj_rgb = CBS(C, 1, 3)
        self.proj_depth = CBS(C, 1, 3)
        # eq. 2: multi-scale modality-specific weights (Conv_1 = 3x3, Conv_2 = 7x7, outer 5x5)
        self.ms_rgb_3 = CBS(C, 1, 3)
        self.ms_rgb_7 = CBS(C, 1, 7)
        self.mix_rgb = CBS(2, 1, 5)
        self.ms_depth_3 = CBS(C, 1, 3)
        self.ms_depth_7 = CBS(C, 1, 7)
        self.mix_depth = CBS(2, 1, 5)
        # eq. 5
        self.channel_emb = ChannelEmbed(C, mode)

    def gate(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(x) if self.gate_kind == "sigmoid" else spatial_softmax(x)

    def forward(self, R: torch.Tensor, D: torch.Tensor, return_aux: bool = False):
        W_fuse = self.proj_rgb(R) + self.proj_depth(D)                                   # eq. 1
        W_rgb = self.mix_rgb(torch.cat([self.ms_rgb_3(R), self.ms_rgb_7(R)], 1))          # eq. 2
        W_depth = self.mix_depth(torch.cat([self.ms_depth_3(D), self.ms_depth_7(D)], 1))
        g = self.gate(W_fuse)                                                             # eq. 3
        A_rgb = self.gate(W_rgb + g)
        A_dep = self.gate(W_depth + g)
        R2 = R * A_dep                                                                    # eq. 4
        D2 = D * A_rgb
        X = torch.cat([R2, D2], 1) if self.mode == "concat" else R2 + D2
        P = self.channel_emb(X)                                                           # eq. 5
        if return_aux:
            return P, {"gate": g, "A_rgb": A_rgb, "A_dep": A_dep}
        return P
