"""DCIRNet top level (docs/design.md#overview).  Attribute names give the state-dict names."""
from __future__ import annotations

from typing import Dict

import torch
import torch.nn as nn

from .config import DcirConfig
from .decoder import UPerHead
from .fusion import CrossModalFusion
from .refine import Refine
from .swin import SwinTransformer


def _swin(cfg: DcirConfig) -> SwinTransformer:
    return SwinTransformer(embed_dim=cfg.embed_dim, depths=cfg.depths, num_heads=cfg.num_heads,
                           window_size=cfg.window_size, shift_size=cfg.shift_size,
                           mlp_ratio=cfg.mlp_ratio, patch_size=cfg.patch_size,
                           in_chans=cfg.in_chans)


class DcirNet(nn.Module):
    def __init__(self, cfg: DcirConfig = None):
        super().__init__()
        cfg = cfg or DcirConfig.paper()
        self.cfg = cfg
        self.backbone_rgb_branch = _swin(cfg)
        self.backbone_xyz_branch = _swin(cfg)
        for i, c in enumerate(cfg.stage_channels):
            self.add_module(f"fusion_{i}", CrossModalFusion(c, cfg.fusion_gate, cfg.fusion_mode))
        self.decode_head_depth_restoration = UPerHead(cfg.stage_channels, cfg.decoder_channels,
                                                      cfg.pool_scales)
        self.refine = Refine(cfg.decoder_channels, cfg.refine_channels, cfg.cspn_steps,
                             cfg.cspn_kernels)
        self._init_refine()

    def _init_refine(self):
        # BP-Net: gamma of each affinity head's second BN starts at 0 -> K = identity
        for k in self.cfg.cspn_kernels:
            head = getattr(self.refine.cspn, f"weight{k}x{k}")
            nn.init.zeros_(head.conv[1].conv.bn.weight)

    def fusions(self):
        return [getattr(self, f"fusion_{i}") for i in range(self.cfg.num_stages)]

    def forward(self, rgb: torch.Tensor, depth_raw: torch.Tensor, return_aux: bool = False):
        """rgb [B,3,H,W] in [0,1]; depth_raw [B,1,H,W] metres (0 = invalid).
        Returns (D_ref, D0) or (D_ref, D0, aux) with every named intermediate."""
        H, W = rgb.shape[2:]
        d3 = depth_raw.repeat(1, 3, 1, 1)
        Fr = self.backbone_rgb_branch(rgb)
        Fd = self.backbone_xyz_branch(d3)
        aux: Dict[str, torch.Tensor] = {}
        P = []
        for i, fus in enumerate(self.fusions()):
            if return_aux:
                p, faux = fus(Fr[i], Fd[i], return_aux=True)
                aux[f"F_rgb_{i}"] = Fr[i]
                aux[f"F_dep_{i}"] = Fd[i]
                for n, v in faux.items():
                    aux[f"fusion_{i}.{n}"] = v
            else:
                p = fus(Fr[i], Fd[i])
            P.append(p)
        F_dec, D0 = self.decode_head_depth_restoration(P, (H, W))
        if not return_aux:
            D_ref = self.refine(F_dec, rgb, D0, depth_raw)
            return D_ref, D0
        D_ref, raux = self.refine(F_dec, rgb, D0, depth_raw, return_aux=True)
        for i, p in enumerate(P):
            aux[f"P_{i}"] = p
        aux["F_dec"] = F_dec
        aux["D0"] = D0
        aux.update(raux)
        aux["D_ref"] = D_ref
        return D_ref, D0, aux


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def part_counts(model: DcirNet) -> Dict[str, int]:
    out = {
        "backbone_rgb_branch": count_parameters(model.backbone_rgb_branch),
        "backbone_xyz_branch": count_parameters(model.backbone_xyz_branch),
    }
    for i, f in enumerate(model.fusions()):
        out[f"fusion_{i}"] = count_parameters(f)
    out["decode_head_depth_restoration"] = count_parameters(model.decode_head_depth_restoration)
    out["refine"] = count_parameters(model.refine)
    out["total"] = count_parameters(model)
    return out
