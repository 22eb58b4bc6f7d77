"""Training loss (docs/design.md#training-loss): SwinDRNet's depth + normal + gradient loss on both
outputs, object / background regions weighted 1.0 / 0.4.

    l(P)  = 1.0*|P-G| + 0.1*mean_xyz|N(P)-N(G)| + 0.6*(|SxP-SxG| + |SyP-SyG|)
    Loss  = sum over regions r (object w=1.0, background w=0.4) of w_r * mean_{pixels in r}( l(D_ref) + 0.4*l(D0) )

Validity: DREDS has dense GT (valid=None, V = 1).  TransCG passes `valid` = (GT >= 0.01); the depth term
uses V and the normal/gradient terms use the 3x3 erosion of V (holes in GT would give huge normals and
gradients).  Each term is averaged over its own mask (region x validity), which is the formula above
exactly when V = 1.  A term whose denominator is 0 is dropped (SwinDRNet would give NaN).
"""
from __future__ import annotations

from typing import Dict, Optional, Sequence, Tuple

import torch
import torch.nn.functional as F

W_DEPTH, W_NORMAL, W_GRAD = 1.0, 0.1, 0.6
W_REFINED, W_COARSE = 1.0, 0.4
W_OBJECT, W_BACKGROUND = 1.0, 0.4

Intrinsics = Tuple[float, float, float, float]   # fx, fy, cx, cy at the loss resolution


def intrinsics_dreds(H: int, W: int) -> Intrinsics:
    """SwinDRNet `api_utils.get_surface_normal`: fx = 446.31*W/640, fy = 446.31*H/360,
    cx = W//2 - 0.5, cy = H//2 - 0.5."""
    return 446.31 * W / 640.0, 446.31 * H / 360.0, W // 2 - 0.5, H // 2 - 0.5


def intrinsics_transcg(K, H: int, W: int) -> Intrinsics:
    """TransCG `get_xyz`: 3x3 K at 1280x720 scaled by W/1280 (fx, cx) and H/720 (fy, cy)."""
    K = torch.as_tensor(K, dtype=torch.float64)
    sx, sy = W / 1280.0, H / 720.0
    return float(K[0, 0]) * sx, float(K[1, 1]) * sy, float(K[0, 2]) * sx, float(K[1, 2]) * sy


def surface_normals(depth: torch.Tensor, intr: Intrinsics) -> torch.Tensor:
    """[B,1,H,W] depth -> [B,3,H,W] unit normals (dx x dy), 0 on the last row and column."""
    fx, fy, cx, cy = intr
    B, _, H, W = depth.shape
    v, u = torch.meshgrid(torch.arange(H, dtype=depth.dtype, device=depth.device),
                          torch.arange(W, dtype=depth.dtype, device=depth.device), indexing="ij")
    Z = depth[:, 0]
    xyz = torch.stack([(u - cx) * Z / fx, (v - cy) * Z / fy, Z], 1)        # [B,3,H,W]
    dx = torch.zeros_like(xyz)
    dy = torch.zeros_like(xyz)
    dx[:, :, :, :-1] = xyz[:, :, :, 1:] - xyz[:, :, :, :-1]
    dy[:, :, :-1, :] = xyz[:, :, 1:, :] - xyz[:, :, :-1, :]
    n = torch.cross(dx, dy, dim=1)
    return n / (n.norm(dim=1, keepdim=True) + 1e-8)


def _sobel(x: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
    sx = torch.tensor([[1, 0, -1], [2, 0, -2], [1, 0, -1]], dtype=x.dtype, device=x.device).view(1, 1, 3, 3)
    sy = torch.tensor([[1, 2, 1], [0, 0, 0], [-1, -2, -1]], dtype=x.dtype, device=x.device).view(1, 1, 3, 3)
    return F.conv2d(x, sx, padding=1), F.conv2d(x, sy, padding=1)


def loss_maps(P: torch.Tensor, G: torch.Tensor, intr: Intrinsics) -> Dict[str, torch.Tensor]:
    """Per-pixel depth, normal and gradient loss maps, each [B,1,H,W]."""
    l_d = (P - G).abs()
    l_n = (surface_normals(P, intr) - surface_normals(G, intr)).abs().mean(1, keepdim=True)
    pgx, pgy = _sobel(P)
    ggx, ggy = _sobel(G)
    l_g = (pgx - ggx).abs() + (pgy - ggy).abs()
    return {"depth": l_d, "normal": l_n, "grad": l_g}


def erode3x3(mask: torch.Tensor) -> torch.Tensor:
    """3x3 binary erosion; pixels outside the image do not count as invalid."""
    return -F.max_pool2d(-mask, 3, stride=1, padding=1)


def dcirnet_loss(D_ref: torch.Tensor, D0: torch.Tensor, gt: torch.Tensor, obj_mask: torch.Tensor,
                 valid: Optional[torch.Tensor] = None, intrinsics: Intrinsics = None,
                 return_parts: bool = False):
    """D_ref, D0, gt, obj_mask (Mo, 1 = object), valid (V, optional): [B,1,H,W]."""
    H, W = gt.shape[2:]
    intr = intrinsics if intrinsics is not None else intrinsics_dreds(H, W)
    Mo = obj_mask.to(gt.dtype)
    if valid is None:
        V = torch.ones_like(gt)
        Ve = V
    else:
        V = valid.to(gt.dtype)
        Ve = erode3x3(V)
    comp_mask = {"depth": V, "normal": Ve, "grad": Ve}
    comp_w = {"depth": W_DEPTH, "normal": W_NORMAL, "grad": W_GRAD}
    maps = {"refined": loss_maps(D_ref, gt, intr), "coarse": loss_maps(D0, gt, intr)}
    pred_w = {"refined": W_REFINED, "coarse": W_COARSE}
    total = D_ref.new_zeros(())
    parts = {}
    for region, R, wr in (("object", Mo, W_OBJECT), ("background", 1 - Mo, W_BACKGROUND)):
        for comp, cm in comp_mask.items():
            m = R * cm
            den = m.sum()
            if float(den) == 0.0:
                continue                              # empty denominator: drop the term
            for pred, wp in pred_w.items():
                val = (maps[pred][comp] * m).sum() / den
                parts[f"{region}/{pred}/{comp}"] = float(val.detach())
                total = total + wr * wp * comp_w[comp] * val
    return (total, parts) if return_parts else total
