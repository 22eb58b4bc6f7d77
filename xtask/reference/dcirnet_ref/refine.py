"""Depth refinement: full-resolution neck + CSPN++ in BP-Net's form (docs/design.md#cspn-refinement).

Propagation, per kernel size k with its own state D_k, t = 1..T:
    D_k <- (1 - phi_k) * LocalConv(D_k, K_k) + phi_k * depth_raw
M = sum_k beta_k D_k after T//2 steps, L = the same after T steps, Hs = [D0, M, L],
alpha = convct([G, Hs]), D_ref = sum_t alpha_t Hs_t.
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Dict, Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F

from .decoder import ConvModule, resize

VALID_THRESHOLD = 1e-3   # BP-Net: valid = depth_raw > 1e-3


class Basic2d(nn.Module):
    """BP-Net Basic2d: Conv3x3 pad 1 (bias only without norm) -> [BN] -> act,
    stored as `.conv.conv`, `.conv.bn`."""

    def __init__(self, cin: int, cout: int, norm: bool = True, act: nn.Module = None):
        super().__init__()
        layers = OrderedDict()
        layers["conv"] = nn.Conv2d(cin, cout, 3, stride=1, padding=1, bias=not norm)
        if norm:
            layers["bn"] = nn.BatchNorm2d(cout)
        layers["act"] = act if act is not None else nn.ReLU()
        self.conv = nn.Sequential(layers)

    def forward(self, x):
        return self.conv(x)


class GenKernel(nn.Module):
    """Affinity head for one kernel size k (eq. 6): kappa' -> l1-normalised neighbours, centre 1-sum."""

    def __init__(self, channels: int, k: int, eps: float = 1e-6):
        super().__init__()
        self.k = k
        self.eps = eps
        self.conv = nn.Sequential(
            Basic2d(channels, channels, norm=True, act=nn.ReLU()),
            Basic2d(channels, k * k - 1, norm=True, act=nn.Identity()),
        )

    def forward(self, G: torch.Tensor) -> torch.Tensor:
        a = self.conv(G)                                          # [B, k²-1, H, W]
        a = a / (a.abs().sum(1, keepdim=True) + self.eps)
        centre = 1 - a.sum(1, keepdim=True)
        half = (self.k * self.k - 1) // 2
        return torch.cat([a[:, :half], centre, a[:, half:]], 1)   # [B, k², H, W]


def local_conv(D: torch.Tensor, K: torch.Tensor, k: int) -> torch.Tensor:
    """out[y,x] = sum_{dy,dx} K[(dy+r)k+(dx+r), y, x] * D[y+dy, x+dx]; taps outside the image are
    skipped (zero padding, no renormalisation), as BP-Net's Conv2dLocal."""
    B, _, H, W = D.shape
    cols = F.unfold(D, kernel_size=k, padding=k // 2).view(B, k * k, H, W)
    return (cols * K).sum(1, keepdim=True)


class CSPN(nn.Module):
    """`refine.cspn`: affinity heads weight{k}x{k}, confidence convmask, kernel weights convck,
    step weights convct."""

    def __init__(self, channels: int, steps: int = 12, kernels: Sequence[int] = (3, 5, 7)):
        super().__init__()
        self.steps = steps
        self.kernels = list(kernels)
        nk = len(self.kernels)
        for k in self.kernels:
            self.add_module(f"weight{k}x{k}", GenKernel(channels, k))
        self.convmask = nn.Sequential(Basic2d(channels, channels, True, nn.ReLU()),
                                      Basic2d(channels, nk, False, nn.Sigmoid()))
        self.convck = nn.Sequential(Basic2d(channels, channels, True, nn.ReLU()),
                                    Basic2d(channels, nk, False, nn.Softmax(dim=1)))
        self.convct = nn.Sequential(Basic2d(channels + 3, channels, True, nn.ReLU()),
                                    Basic2d(channels, 3, False, nn.Softmax(dim=1)))

    def forward(self, G, D0, depth_raw, return_aux: bool = False):
        kernels = {k: getattr(self, f"weight{k}x{k}")(G) for k in self.kernels}
        valid = (depth_raw > VALID_THRESHOLD).to(G.dtype)
        phi = self.convmask(G) * valid                            # eq. 7 confidence  [B, nk, H, W]
        beta = self.convck(G)                                     # kernel weights    [B, nk, H, W]
        states = [D0 for _ in self.kernels]
        M = D0 if self.steps // 2 == 0 else None   # t = floor(T/2) = 0 only when T < 2
        for t in range(1, self.steps + 1):
            for i, k in enumerate(self.kernels):
                p = phi[:, i:i + 1]
                states[i] = (1 - p) * local_conv(states[i], kernels[k], k) + p * depth_raw
            if t == self.steps // 2:
                M = sum(beta[:, i:i + 1] * states[i] for i in range(len(self.kernels)))
        L = sum(beta[:, i:i + 1] * states[i] for i in range(len(self.kernels)))
        Hs = torch.cat([D0, M, L], 1)
        alpha = self.convct(torch.cat([G, Hs], 1))                # eq. 8 step weights
        D_ref = (alpha * Hs).sum(1, keepdim=True)
        if not return_aux:
            return D_ref
        aux = {"phi": phi, "beta": beta, "M": M, "L": L, "alpha": alpha}
        for k in self.kernels:
            aux[f"K{k}"] = kernels[k]
        return D_ref, aux


class Refine(nn.Module):
    """`refine`: neck (docs/design.md#neck) then CSPN."""

    def __init__(self, decoder_channels: int, channels: int = 32, steps: int = 12,
                 kernels: Sequence[int] = (3, 5, 7)):
        super().__init__()
        self.neck_reduce = ConvModule(decoder_channels, channels, 1)
        self.neck_fuse = ConvModule(channels + 5, channels, 3, padding=1)
        self.cspn = CSPN(channels, steps, kernels)

    def forward(self, F_dec, rgb, D0, depth_raw, return_aux: bool = False):
        H, W = D0.shape[2:]
        r = resize(self.neck_reduce(F_dec), (H, W))
        G = self.neck_fuse(torch.cat([r, rgb, D0, depth_raw], 1))
        if not return_aux:
            return self.cspn(G, D0, depth_raw)
        D_ref, aux = self.cspn(G, D0, depth_raw, return_aux=True)
        aux = {"G": G, **aux}
        return D_ref, aux
