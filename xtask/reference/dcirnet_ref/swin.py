"""Swin-T backbone, SwinDRNet segmentation style (docs/design.md#swin-backbone).

Semantics that differ from classification Swin / timm (docs/design.md#other-swin-implementations):
  * the image is zero-padded to a multiple of the patch size on the right/bottom;
  * inside a block, LN1 runs first and the token grid is then zero-padded to a multiple of the
    window, so padded tokens are exact zeros and act as keys with K = b_k, V = b_v;
    they are never masked for being padding;
  * odd blocks are ALWAYS shifted by ``shift_size`` and masked, even when the padded grid is a
    single 7x7 window; the window is never clipped;
  * the shift mask (-100) comes from region labels of the padded (Hp, Wp) grid;
  * patch merging zero-pads odd grids and consumes the un-normed tokens;
  * each stage output goes through its own LayerNorm ``norm{i}`` on the unpadded tokens.
"""
from __future__ import annotations

from typing import List, Optional, Tuple

import torch
import torch.nn as nn
import torch.nn.functional as F


def _trunc_normal_(t: torch.Tensor, std: float = 0.02) -> None:
    nn.init.trunc_normal_(t, std=std, a=-2 * std, b=2 * std)


def window_partition(x: torch.Tensor, ws: int) -> torch.Tensor:
    """[B, Hp, Wp, C] -> [B*nW, ws*ws, C]; window id = wr*(Wp/ws)+wc, token id = r*ws+c."""
    B, H, W, C = x.shape
    x = x.view(B, H // ws, ws, W // ws, ws, C)
    return x.permute(0, 1, 3, 2, 4, 5).reshape(-1, ws * ws, C)


def window_reverse(windows: torch.Tensor, ws: int, H: int, W: int) -> torch.Tensor:
    """[B*nW, ws*ws, C] -> [B, H, W, C]."""
    C = windows.shape[-1]
    B = windows.shape[0] // ((H // ws) * (W // ws))
    x = windows.view(B, H // ws, W // ws, ws, ws, C)
    return x.permute(0, 1, 3, 2, 4, 5).reshape(B, H, W, C)


def relative_position_index(ws: int) -> torch.Tensor:
    """idx(a, b) = (ya - yb + ws-1) * (2ws-1) + (xa - xb + ws-1), int64 [ws², ws²]."""
    coords = torch.stack(torch.meshgrid(torch.arange(ws), torch.arange(ws), indexing="ij"))
    flat = coords.flatten(1)                                   # [2, ws²]
    rel = (flat[:, :, None] - flat[:, None, :]).permute(1, 2, 0)  # [ws², ws², 2]
    rel = rel + (ws - 1)
    return (rel[..., 0] * (2 * ws - 1) + rel[..., 1]).to(torch.int64)


def shift_attention_mask(Hp: int, Wp: int, ws: int, shift: int,
                         device=None, dtype=torch.float32) -> torch.Tensor:
    """Mask [nW, ws², ws²] of 0 / -100 from region labels of the padded grid."""
    img = torch.zeros(1, Hp, Wp, 1, device=device, dtype=dtype)
    slices = (slice(0, -ws), slice(-ws, -shift), slice(-shift, None))
    cnt = 0
    for hs in slices:
        for wsl in slices:
            img[:, hs, wsl, :] = cnt
            cnt += 1
    win = window_partition(img, ws).squeeze(-1)               # [nW, ws²]
    diff = win.unsqueeze(1) - win.unsqueeze(2)
    return diff.masked_fill(diff != 0, -100.0).masked_fill(diff == 0, 0.0)


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x):
        return self.fc2(self.act(self.fc1(x)))


class WindowAttention(nn.Module):
    """W-MSA with relative position bias."""

    def __init__(self, dim: int, window_size: int, num_heads: int):
        super().__init__()
        self.dim = dim
        self.window_size = window_size
        self.num_heads = num_heads
        self.head_dim = dim // num_heads
        self.scale = self.head_dim ** -0.5
        self.relative_position_bias_table = nn.Parameter(
            torch.zeros((2 * window_size - 1) ** 2, num_heads))
        self.register_buffer("relative_position_index", relative_position_index(window_size))
        self.qkv = nn.Linear(dim, dim * 3, bias=True)
        self.proj = nn.Linear(dim, dim)
        _trunc_normal_(self.relative_position_bias_table)

    def relative_position_bias(self) -> torch.Tensor:
        n = self.window_size ** 2
        rpb = self.relative_position_bias_table[self.relative_position_index.view(-1)]
        return rpb.view(n, n, self.num_heads).permute(2, 0, 1).contiguous()   # [nH, N, N]

    def forward(self, x: torch.Tensor, mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        B_, N, C = x.shape
        qkv = self.qkv(x).reshape(B_, N, 3, self.num_heads, self.head_dim).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]                        # [B_, nH, N, hd]
        attn = (q * self.scale) @ k.transpose(-2, -1)
        attn = attn + self.relative_position_bias().unsqueeze(0)
        if mask is not None:
            nW = mask.shape[0]
            attn = attn.view(B_ // nW, nW, self.num_heads, N, N) + mask.unsqueeze(1).unsqueeze(0)
            attn = attn.view(-1, self.num_heads, N, N)
        attn = attn.softmax(dim=-1)
        x = (attn @ v).transpose(1, 2).reshape(B_, N, C)
        return self.proj(x)


class SwinTransformerBlock(nn.Module):
    def __init__(self, dim: int, num_heads: int, window_size: int, shift_size: int, mlp_ratio: int):
        super().__init__()
        self.window_size = window_size
        self.shift_size = shift_size
        self.norm1 = nn.LayerNorm(dim)
        self.attn = WindowAttention(dim, window_size, num_heads)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = Mlp(dim, dim * mlp_ratio)

    def forward(self, x: torch.Tensor, H: int, W: int, attn_mask: Optional[torch.Tensor]):
        B, L, C = x.shape
        assert L == H * W
        ws, s = self.window_size, self.shift_size
        shortcut = x
        y = self.norm1(x).view(B, H, W, C)
        pad_b = (ws - H % ws) % ws
        pad_r = (ws - W % ws) % ws
        y = F.pad(y, (0, 0, 0, pad_r, 0, pad_b))               # after LN1: padded tokens are 0
        Hp, Wp = H + pad_b, W + pad_r
        if s > 0:
            y = torch.roll(y, shifts=(-s, -s), dims=(1, 2))
            mask = attn_mask
        else:
            mask = None
        win = window_partition(y, ws)
        win = self.attn(win, mask=mask)
        y = window_reverse(win, ws, Hp, Wp)
        if s > 0:
            y = torch.roll(y, shifts=(s, s), dims=(1, 2))
        y = y[:, :H, :W, :].reshape(B, H * W, C)
        x = shortcut + y
        x = x + self.mlp(self.norm2(x))
        return x


class PatchMerging(nn.Module):
    """2x2 gather (order (0,0),(1,0),(0,1),(1,1)) -> LN(4C) -> Linear 4C->2C, no bias."""

    def __init__(self, dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(4 * dim)
        self.reduction = nn.Linear(4 * dim, 2 * dim, bias=False)

    def forward(self, x: torch.Tensor, H: int, W: int):
        B, L, C = x.shape
        x = x.view(B, H, W, C)
        if H % 2 or W % 2:
            x = F.pad(x, (0, 0, 0, W % 2, 0, H % 2))
        x0 = x[:, 0::2, 0::2, :]
        x1 = x[:, 1::2, 0::2, :]
        x2 = x[:, 0::2, 1::2, :]
        x3 = x[:, 1::2, 1::2, :]
        x = torch.cat([x0, x1, x2, x3], -1)
        Hn, Wn = x.shape[1], x.shape[2]
        x = x.view(B, Hn * Wn, 4 * C)
        return self.reduction(self.norm(x)), Hn, Wn


class BasicLayer(nn.Module):
    """One Swin stage: blocks (odd ones shifted), then optional PatchMerging (`downsample`)."""

    def __init__(self, dim: int, depth: int, num_heads: int, window_size: int, shift_size: int,
                 mlp_ratio: int, downsample: bool):
        super().__init__()
        self.window_size = window_size
        self.shift_size = shift_size
        self.blocks = nn.ModuleList([
            SwinTransformerBlock(dim, num_heads, window_size,
                                 0 if j % 2 == 0 else shift_size, mlp_ratio)
            for j in range(depth)])
        self.downsample = PatchMerging(dim) if downsample else None

    def forward(self, x: torch.Tensor, H: int, W: int):
        ws = self.window_size
        Hp = -(-H // ws) * ws
        Wp = -(-W // ws) * ws
        mask = None
        if any(b.shift_size > 0 for b in self.blocks):
            mask = shift_attention_mask(Hp, Wp, ws, self.shift_size, x.device, x.dtype)
        for blk in self.blocks:
            x = blk(x, H, W, mask)
        if self.downsample is not None:
            xd, Hn, Wn = self.downsample(x, H, W)
        else:
            xd, Hn, Wn = x, H, W
        return x, xd, Hn, Wn


class PatchEmbed(nn.Module):
    def __init__(self, patch_size: int, in_chans: int, embed_dim: int):
        super().__init__()
        self.patch_size = patch_size
        self.proj = nn.Conv2d(in_chans, embed_dim, kernel_size=patch_size, stride=patch_size)
        self.norm = nn.LayerNorm(embed_dim)

    def forward(self, x: torch.Tensor):
        p = self.patch_size
        _, _, H, W = x.shape
        x = F.pad(x, (0, (p - W % p) % p, 0, (p - H % p) % p))   # right, bottom; zeros
        x = self.proj(x)
        h, w = x.shape[2], x.shape[3]
        x = self.norm(x.flatten(2).transpose(1, 2))
        return x, h, w


class SwinTransformer(nn.Module):
    """`backbone_rgb_branch` / `backbone_xyz_branch` (docs/design.md#configurations)."""

    def __init__(self, embed_dim=96, depths=(2, 2, 6, 2), num_heads=(3, 6, 12, 24),
                 window_size=7, shift_size=3, mlp_ratio=4, patch_size=4, in_chans=3):
        super().__init__()
        self.num_layers = len(depths)
        self.num_features = [embed_dim * 2 ** i for i in range(self.num_layers)]
        self.patch_embed = PatchEmbed(patch_size, in_chans, embed_dim)
        self.layers = nn.ModuleList([
            BasicLayer(self.num_features[i], depths[i], num_heads[i], window_size, shift_size,
                       mlp_ratio, downsample=i < self.num_layers - 1)
            for i in range(self.num_layers)])
        for i in range(self.num_layers):
            self.add_module(f"norm{i}", nn.LayerNorm(self.num_features[i]))
        self.apply(self._init_weights)

    @staticmethod
    def _init_weights(m):
        if isinstance(m, nn.Linear):
            _trunc_normal_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.LayerNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)

    def forward(self, x: torch.Tensor, normed: bool = True) -> List[torch.Tensor]:
        """Returns the stage outputs F^i as [B, C_i, h_i, w_i].  ``normed=False`` skips norm{i}
        (used to compare with timm / torchvision, which have no per-stage norms)."""
        t, h, w = self.patch_embed(x)
        outs = []
        for i, layer in enumerate(self.layers):
            x_out, t, hn, wn = layer(t, h, w)
            if normed:
                x_out = getattr(self, f"norm{i}")(x_out)
            outs.append(x_out.view(-1, h, w, self.num_features[i]).permute(0, 3, 1, 2).contiguous())
            h, w = hn, wn
        return outs
