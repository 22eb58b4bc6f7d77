#!/usr/bin/env python3
"""Independent checks of the DCIRNet PyTorch reference (dcirnet_ref) against docs/design.md and against
timm / torchvision Swin-T.  Prints every measured number; exits non-zero on any failure.

    .venv-ref/bin/python xtask/reference/check_reference.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import traceback

import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dcirnet_ref import DcirConfig, DcirNet, count_parameters, part_counts  # noqa: E402
from dcirnet_ref.export import (load_backbone_weights, load_dcirnet_safetensors,  # noqa: E402
                                save_dcirnet_safetensors)
from dcirnet_ref.loss import dcirnet_loss, intrinsics_dreds, intrinsics_transcg  # noqa: E402
from dcirnet_ref.refine import local_conv  # noqa: E402
from dcirnet_ref.swin import SwinTransformer, shift_attention_mask  # noqa: E402

torch.set_num_threads(2)

FAILURES = []


def check(cond: bool, what: str) -> bool:
    print(("  PASS " if cond else "  FAIL ") + what)
    if not cond:
        FAILURES.append(what)
    return cond


def section(title: str):
    print("\n== " + title)


def maxabs(a, b) -> float:
    return float((a.double() - b.double()).abs().max())


def maxrel(a, b) -> float:
    return maxabs(a, b) / max(float(b.double().abs().max()), 1e-300)


# ------------------------------------------------------------------------------------------------
def randomize_(module: nn.Module, seed: int, rpb_std: float = 0.5) -> None:
    """Weights that make every term matter: O(1) activations, RPB std 0.5, LN affine != (1, 0)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in module.named_parameters():
            n = torch.randn(p.shape, generator=g, dtype=torch.float64)
            if name.endswith("relative_position_bias_table"):
                v = rpb_std * n
            elif p.ndim == 1 and ("norm" in name) and name.endswith("weight"):
                v = 1 + 0.1 * n
            elif p.ndim == 1:
                v = 0.1 * n
            else:
                fan_in = p[0].numel()
                v = n / fan_in ** 0.5
            p.copy_(v.to(p.dtype))


# ------------------------------------------------------------------------------------------------
def check_param_counts():
    section("parameter counts (docs/design.md#compute)")
    spec = {
        "paper": {"backbone_rgb_branch": 27_520_698, "backbone_xyz_branch": 27_520_698,
                  "fusion_0": 60_596, "fusion_1": 213_236, "fusion_2": 794_996, "fusion_3": 3_064_436,
                  "decode_head_depth_restoration": 31_420_929, "refine": 109_513, "total": 90_705_102},
        "tiny": {"backbone_rgb_branch": 2_282_926, "backbone_xyz_branch": 2_282_926,
                 "decode_head_depth_restoration": 634_433, "refine": 31_545, "total": 5_739_494,
                 "fusion_sum": 507_664},
    }
    for name, want in spec.items():
        m = DcirNet(DcirConfig.preset(name))
        got = part_counts(m)
        got["fusion_sum"] = sum(got[f"fusion_{i}"] for i in range(4))
        for part, n in want.items():
            check(got[part] == n, f"{name:5s} {part:32s} {got[part]:>12,d} (expected {n:,d})")
    m = DcirNet(DcirConfig.micro())
    print(f"  info  micro total {count_parameters(m):,d}")


def check_config_and_names():
    section("config JSON and state-dict names/shapes")
    want = ('{"embed_dim":32,"depths":[2,2,2,2],"num_heads":[1,2,4,8],"window_size":7,"shift_size":3,'
            '"mlp_ratio":4,"patch_size":4,"in_chans":3,"decoder_channels":64,"pool_scales":[1,2,3,6],'
            '"refine_channels":16,"cspn_steps":12,"cspn_kernels":[3,5,7],"fusion_gate":"sigmoid",'
            '"fusion_mode":"concat"}')
    check(DcirConfig.tiny().to_json() == want, "tiny().to_json() is exactly the dcirnet.config schema")
    for p in ("paper", "tiny", "micro"):
        c = DcirConfig.preset(p)
        check(DcirConfig.from_json(c.to_json()) == c, f"{p} JSON round trip")
    sd = DcirNet(DcirConfig.paper()).state_dict()
    spot = {
        "backbone_rgb_branch.patch_embed.proj.weight": (96, 3, 4, 4),
        "backbone_rgb_branch.layers.0.blocks.1.attn.qkv.weight": (288, 96),
        "backbone_xyz_branch.layers.2.blocks.5.attn.relative_position_bias_table": (169, 12),
        "backbone_xyz_branch.layers.3.blocks.1.attn.relative_position_index": (49, 49),
        "backbone_rgb_branch.layers.2.downsample.reduction.weight": (768, 1536),
        "backbone_rgb_branch.norm3.weight": (768,),
        "fusion_0.channel_emb.channel_embed.1.weight": (96, 1, 3, 3),
        "fusion_3.channel_emb.residual.weight": (768, 1536, 1, 1),
        "fusion_2.mix_depth.conv.weight": (1, 2, 5, 5),
        "fusion_1.ms_rgb_7.bn.running_var": (1,),
        "decode_head_depth_restoration.psp_modules.3.1.conv.weight": (512, 768, 1, 1),
        "decode_head_depth_restoration.bottleneck.conv.weight": (512, 2816, 3, 3),
        "decode_head_depth_restoration.fpn_bottleneck.conv.weight": (512, 2048, 3, 3),
        "decode_head_depth_restoration.conv_seg.bias": (1,),
        "refine.neck_reduce.conv.weight": (32, 512, 1, 1),
        "refine.neck_fuse.conv.weight": (32, 37, 3, 3),
        "refine.cspn.weight7x7.conv.1.conv.bn.weight": (48,),
        "refine.cspn.weight3x3.conv.0.conv.conv.weight": (32, 32, 3, 3),
        "refine.cspn.convmask.1.conv.conv.bias": (3,),
        "refine.cspn.convct.0.conv.conv.weight": (32, 35, 3, 3),
    }
    ok = all(k in sd and tuple(sd[k].shape) == s for k, s in spot.items())
    check(ok, f"{len(spot)} spot-checked state-dict names/shapes present")
    if not ok:
        for k, s in spot.items():
            print("     ", k, tuple(sd[k].shape) if k in sd else "MISSING", s)
    ints = sorted({str(v.dtype) for k, v in sd.items() if not v.is_floating_point()})
    check(ints == ["torch.int64"], f"non-float entries are int64 ({ints})")
    pat = re.compile(r"(relative_position_index|num_batches_tracked)$")
    check(all(bool(pat.search(k)) == (not v.is_floating_point()) for k, v in sd.items()),
          "the only integer entries are relative_position_index and num_batches_tracked")
    print(f"  info  paper state dict: {len(sd)} entries; tiny: {len(DcirNet(DcirConfig.tiny()).state_dict())}")
    # The engine's schema of the paper configuration, committed as tests/golden/paper_schema.json
    # (tests/weights.rs checks the engine against the same file): every weight, no buffer.
    import json
    schema_path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tests", "golden",
                               "paper_schema.json")
    with open(schema_path) as f:
        engine = {k: tuple(v) for k, v in json.load(f).items()}
    ours = {k: tuple(v.shape) for k, v in sd.items() if not pat.search(k)}
    check(ours == engine, f"paper state dict ({len(ours)} weights) is the engine's schema ({len(engine)} names and shapes)")
    if ours != engine:
        print("      missing from the engine's:", sorted(set(ours) - set(engine))[:5])
        print("      missing here:", sorted(set(engine) - set(ours))[:5])
        print("      shapes differ:", [k for k in ours if k in engine and ours[k] != engine[k]][:5])


# ------------------------------------------------------------------------------------------------
def _timm_features(tm, x):
    t = tm.patch_embed(x)                       # NHWC
    outs = []
    for layer in tm.layers:
        t = layer(t)
        outs.append(t.permute(0, 3, 1, 2))
    return outs


def _report_stages(label, ours, theirs, norms, stages_assert, tol, dtype_name):
    for i, (a, b) in enumerate(zip(ours, theirs)):
        ea = maxabs(a, b)
        er = maxrel(a, b)
        # also compare after our stage norm (the real F^i)
        na = norms[i](a.permute(0, 2, 3, 1))
        nb = norms[i](b.permute(0, 2, 3, 1))
        en = maxabs(na, nb)
        msg = (f"{label} {dtype_name} stage {i} {tuple(a.shape)}: max|d| {ea:.3e} (rel {er:.3e}, "
               f"max|ref| {float(b.abs().max()):.2f}); after norm{i}: max|d| {en:.3e}")
        if i in stages_assert:
            if dtype_name == "f32":
                check(ea <= tol and en <= tol, msg)
            else:
                check(ea <= 1e-10 and en <= 1e-10, msg)
        else:
            print("  info  " + msg + "  (not expected to match: docs/design.md#other-swin-implementations)")


def check_timm(quick: bool):
    section("backbone vs timm swin_tiny_patch4_window7_224 at 224x224 (same weights)")
    import timm
    print(f"  info  timm {timm.__version__}, torch {torch.__version__}")
    tm = timm.create_model("swin_tiny_patch4_window7_224", pretrained=False, num_classes=0).eval()
    randomize_(tm, seed=1)
    ours = DcirNet(DcirConfig.paper()).backbone_rgb_branch.eval()
    # load through the public loader (timm key naming, its downsample opens the next stage)
    wrapper = DcirNet(DcirConfig.paper())
    rep = load_backbone_weights(wrapper, tm.state_dict(), branches=("rgb",), verbose=False)
    ours = wrapper.backbone_rgb_branch.eval()
    print(f"  info  loader: source={rep['source']} loaded={len(rep['loaded'])} skipped="
          f"{[k for k, _ in rep['skipped']]} not_loaded={len(rep['missing'])}")
    check(rep["source"] == "timm" and all(re.search(r"norm\d\.|relative_position_index", k)
                                          for k in rep["missing"]),
          "timm state dict loads into every backbone parameter except norm0..3")
    g = torch.Generator().manual_seed(2)
    x = torch.rand(2, 3, 224, 224, generator=g)
    norms = [getattr(ours, f"norm{i}") for i in range(4)]
    attns = [m for m in tm.modules() if hasattr(m, "fused_attn")]
    for fused in (False, True):
        # timm's default for Swin is the explicit q@k^T path; the fused SDPA path is checked as well
        for a_ in attns:
            a_.fused_attn = fused
        label = f"timm{'(fused SDPA)' if fused else ''} 224x224"
        for dt, name in ((torch.float32, "f32"), (torch.float64, "f64")):
            tm.to(dt); ours.to(dt)
            with torch.no_grad():
                a = ours(x.to(dt), normed=False)
                b = _timm_features(tm, x.to(dt))
                _report_stages(label, a, b, norms, stages_assert=(0, 1, 2), tol=1e-5, dtype_name=name)
    # timm with always_partition=True keeps window 7 / shift 3 on the 7x7 stage-3 grid, which is the
    # SwinDRNet semantics; at 224x224 there is no padding, so all four stages must agree.
    tm2 = timm.create_model("swin_tiny_patch4_window7_224", pretrained=False, num_classes=0,
                            always_partition=True).eval()
    tm2.load_state_dict(tm.state_dict())
    for dt, name in ((torch.float32, "f32"), (torch.float64, "f64")):
        tm2.to(dt); ours.to(dt)
        with torch.no_grad():
            _report_stages("timm(always_partition) 224x224", ours(x.to(dt), normed=False),
                           _timm_features(tm2, x.to(dt)), norms, (0, 1, 2, 3), 1e-5, name)
    # info only: timm rolls before padding, so at 240x320 it differs from SwinDRNet semantics
    tm3 = timm.create_model("swin_tiny_patch4_window7_224", pretrained=False, num_classes=0,
                            img_size=(240, 320)).eval()
    tm3.load_state_dict(tm.state_dict())
    x3 = torch.rand(1, 3, 240, 320, generator=g)
    tm3.double(); ours.double()
    with torch.no_grad():
        _report_stages("timm 240x320", ours(x3.double(), normed=False), _timm_features(tm3, x3.double()),
                       norms, (), 1e-5, "f64")
    tm.float(); ours.float()


def _tv_to_ours(tv_sd):
    out = {}
    for k, v in tv_sd.items():
        if k.startswith("features.0.0."):
            out["patch_embed.proj." + k[len("features.0.0."):]] = v
        elif k.startswith("features.0.2."):
            out["patch_embed.norm." + k[len("features.0.2."):]] = v
        else:
            m = re.match(r"features\.(\d+)\.(.*)$", k)
            if not m:
                continue   # final norm, head
            f, rest = int(m.group(1)), m.group(2)
            if f % 2 == 1:   # stage (f-1)/2 blocks
                i = (f - 1) // 2
                j, sub = rest.split(".", 1)
                sub = sub.replace("mlp.0.", "mlp.fc1.").replace("mlp.3.", "mlp.fc2.")
                if sub.endswith("relative_position_index"):
                    continue
                out[f"layers.{i}.blocks.{j}.{sub}"] = v
            else:            # PatchMerging closing stage f/2 - 1
                out[f"layers.{f // 2 - 1}.downsample.{rest}"] = v
    return out


def check_torchvision(quick: bool):
    import torchvision
    print(f"\n== backbone vs torchvision swin_t (torchvision {torchvision.__version__}, same weights)")
    tv = torchvision.models.swin_t(weights=None).eval()
    randomize_(tv, seed=3)
    ours = SwinTransformer().eval()
    mapped = _tv_to_ours(tv.state_dict())
    missing, unexpected = ours.load_state_dict(mapped, strict=False)
    check(not unexpected and all(re.search(r"norm\d\.|relative_position_index", k) for k in missing),
          f"torchvision weights map onto every backbone parameter ({len(mapped)} tensors)")
    idx_ok = all(torch.equal(tv.features[2 * i + 1][0].attn.relative_position_index.view(49, 49),
                             ours.layers[i].blocks[0].attn.relative_position_index) for i in range(4))
    check(idx_ok, "torchvision relative_position_index equals ours (docs/design.md#window-attention)")
    norms = [getattr(ours, f"norm{i}") for i in range(4)]

    def tv_feats(x):
        outs = []
        t = tv.features[0](x)
        for f in range(1, 8):
            t = tv.features[f](t)
            if f % 2 == 1:
                outs.append(t.permute(0, 3, 1, 2))
        return outs

    g = torch.Generator().manual_seed(4)
    for (H, W), stages in (((224, 224), (0, 1, 2)), ((240, 320), (0, 1, 2, 3))):
        x = torch.rand(1, 3, H, W, generator=g)
        for dt, name in ((torch.float32, "f32"), (torch.float64, "f64")):
            tv.to(dt); ours.to(dt)
            with torch.no_grad():
                _report_stages(f"torchvision {H}x{W}", ours(x.to(dt), normed=False), tv_feats(x.to(dt)),
                               norms, stages, 1e-5, name)
    tv.float(); ours.float()


# ------------------------------------------------------------------------------------------------
def check_swin_semantics():
    section("Swin semantics (docs/design.md#swin-backbone)")
    m = shift_attention_mask(7, 7, 7, 3)
    lab = torch.zeros(7)
    lab[:4], lab[4:] = 1, 2
    reg = (3 * lab[:, None] + lab[None, :]).flatten()
    want = torch.where(reg[:, None] == reg[None, :], 0.0, -100.0)
    check(m.shape == (1, 49, 49) and torch.equal(m[0], want),
          "Hp=Wp=7 mask splits the single window into 4 regions (rows 0-3 / 4-6)")
    check(shift_attention_mask(63, 84, 7, 3).shape == (108, 49, 49), "240x320 stage-0 mask has 108 windows")
    sw = SwinTransformer(embed_dim=32, depths=(2, 2, 2, 2), num_heads=(1, 2, 4, 8)).eval()
    randomize_(sw, seed=5)
    shapes_ok = True
    for H, W in ((1, 1), (5, 3), (97, 131), (126, 224), (240, 320)):
        with torch.no_grad():
            outs = sw(torch.rand(1, 3, H, W))
        h, w = -(-H // 4), -(-W // 4)
        for i, o in enumerate(outs):
            shapes_ok &= tuple(o.shape[2:]) == (h, w) and bool(torch.isfinite(o).all())
            h, w = -(-h // 2), -(-w // 2)
        print(f"  info  {H}x{W}: stage grids {[tuple(o.shape[2:]) for o in outs]}")
    check(shapes_ok, "any HxW >= 1 works: grids ceil(H/4) then ceil(/2), outputs finite")
    # padded keys are attended with K=b_k, V=b_v: zeroing the qkv bias changes outputs at 126x224
    x = torch.rand(1, 3, 126, 224)
    with torch.no_grad():
        # odd blocks always shifted: stage 3 block 1 has shift 3 even on a 4x7 grid
        check(all(l.blocks[1].shift_size == 3 for l in sw.layers), "every odd block has shift 3")
        # stage norms are applied to unpadded tokens, merging consumes un-normed tokens
        a = sw(x, normed=True)
        b = sw(x, normed=False)
        nrm = [getattr(sw, f"norm{i}") for i in range(4)]
        e = max(maxabs(a[i], nrm[i](b[i].permute(0, 2, 3, 1)).permute(0, 3, 1, 2)) for i in range(4))
        check(e == 0.0, f"normed=True == norm_i(normed=False) (max|d| {e:.1e})")


def check_resize_and_pool_formulas():
    section("bilinear resize and adaptive-avg-pool formulas vs PyTorch")
    import math

    def bilinear_1d(n_in, n_out):
        Wm = torch.zeros(n_out, n_in, dtype=torch.float64)
        for d in range(n_out):
            src = max((d + 0.5) * n_in / n_out - 0.5, 0.0)
            i0 = int(math.floor(src))
            i0 = min(i0, n_in - 1)
            i1 = min(i0 + 1, n_in - 1)
            lam = src - i0
            Wm[d, i0] += 1 - lam
            Wm[d, i1] += lam
        return Wm

    worst = 0.0
    for (hi, wi), (ho, wo) in (((32, 56), (126, 224)), ((7, 7), (14, 14)), ((1, 1), (4, 7)), ((2, 2), (4, 7)),
                               ((6, 6), (4, 7)), ((60, 80), (240, 320)), ((15, 20), (30, 40)), ((8, 10), (15, 20))):
        x = torch.randn(1, 2, hi, wi, dtype=torch.float64)
        y = F.interpolate(x, size=(ho, wo), mode="bilinear", align_corners=False)
        z = torch.einsum("oh,bchw,pw->bcop", bilinear_1d(hi, ho), x, bilinear_1d(wi, wo))
        worst = max(worst, maxabs(y, z))
    check(worst < 1e-12, f"bilinear (align_corners=False) == src=max((d+.5)in/out-.5,0) formula (max|d| {worst:.1e})")

    def pool_1d(n_in, s):
        Wm = torch.zeros(s, n_in, dtype=torch.float64)
        for o in range(s):
            a, b = (o * n_in) // s, -((-(o + 1) * n_in) // s)
            Wm[o, a:b] = 1.0 / (b - a)
        return Wm

    worst = 0.0
    for h, w in ((7, 7), (8, 10), (4, 7), (1, 1), (3, 5)):
        for s in (1, 2, 3, 6):
            x = torch.randn(1, 2, h, w, dtype=torch.float64)
            y = F.adaptive_avg_pool2d(x, s)
            z = torch.einsum("oh,bchw,pw->bcop", pool_1d(h, s), x, pool_1d(w, s))
            worst = max(worst, maxabs(y, z))
    check(worst < 1e-12, f"adaptive avg pool == bins [floor(o*In/S), ceil((o+1)*In/S)) (max|d| {worst:.1e})")


def check_refine_and_fusion():
    section("refinement and fusion sanity (docs/design.md#cross-modal-fusion, #cspn-refinement)")
    torch.manual_seed(6)
    # LocalConv vs a naive loop with skipped out-of-image taps
    D = torch.rand(1, 1, 6, 9, dtype=torch.float64)
    for k in (3, 5, 7):
        K = torch.randn(1, k * k, 6, 9, dtype=torch.float64)
        r = k // 2
        ref = torch.zeros_like(D)
        for y in range(6):
            for x in range(9):
                s = 0.0
                for dy in range(-r, r + 1):
                    for dx in range(-r, r + 1):
                        yy, xx = y + dy, x + dx
                        if 0 <= yy < 6 and 0 <= xx < 9:
                            s += K[0, (dy + r) * k + (dx + r), y, x] * D[0, 0, yy, xx]
                ref[0, 0, y, x] = s
        check(maxabs(local_conv(D, K, k), ref) < 1e-12, f"local_conv k={k} equals the naive loop")
    # default init (gamma=0 on affinity heads) and no valid depth: D_ref == D0 exactly
    cfg = DcirConfig.micro()
    m = DcirNet(cfg).eval().double()
    rgb = torch.rand(1, 3, 40, 52, dtype=torch.float64)
    dep = torch.zeros(1, 1, 40, 52, dtype=torch.float64)
    with torch.no_grad():
        Dr, D0, aux = m(rgb, dep, return_aux=True)
    check(maxabs(Dr, D0) < 1e-12, f"gamma=0 init and no valid depth: D_ref == D0 (max|d| {maxabs(Dr, D0):.1e})")
    randomize_(m, seed=7, rpb_std=0.5)
    dep = (torch.rand(1, 1, 40, 52, dtype=torch.float64) + 0.4) * (torch.rand(1, 1, 40, 52) > 0.3)
    with torch.no_grad():
        Dr, D0, aux = m(rgb, dep, return_aux=True)
    for k in cfg.cspn_kernels:
        K = aux[f"K{k}"]
        c = K[:, (k * k) // 2]
        check(maxabs(K.sum(1), torch.ones_like(K.sum(1))) < 1e-12 and bool((c > 0).all() and (c < 2).all()),
              f"K{k}: sums to 1 per pixel, centre in (0,2) (centre range [{float(c.min()):.3f}, {float(c.max()):.3f}])")
    check(bool((aux["phi"][(dep <= 1e-3).expand_as(aux["phi"])] == 0).all()), "phi = 0 where depth_raw <= 1e-3")
    check(maxabs(aux["beta"].sum(1), torch.ones(1, 40, 52)) < 1e-12 and
          maxabs(aux["alpha"].sum(1), torch.ones(1, 40, 52)) < 1e-12, "beta and alpha sum to 1 over channels")
    # fusion variants
    for gate, mode in (("softmax", "sum"), ("softmax", "concat"), ("sigmoid", "sum")):
        c2 = DcirConfig.micro(fusion_gate=gate, fusion_mode=mode)
        m2 = DcirNet(c2).eval()
        with torch.no_grad():
            Dr2, D02, a2 = m2(rgb.float(), dep.float(), return_aux=True)
        ok = all(bool(torch.isfinite(v).all()) for v in a2.values())
        if gate == "softmax":
            s = a2["fusion_0.A_rgb"].flatten(2).sum(-1)
            ok &= maxabs(s, torch.ones_like(s)) < 1e-5
        dn = count_parameters(DcirNet(DcirConfig.micro())) - count_parameters(m2)
        want = 0 if mode == "concat" else sum(3 * C * C for C in c2.stage_channels)
        check(ok and dn == want, f"fusion gate={gate} mode={mode}: runs, finite, gates sum to 1 over h*w "
              f"for softmax; parameter delta {dn} (expected {want})")


def check_folding():
    section("BN folding and depth patch-embed fold")
    torch.manual_seed(8)
    m = DcirNet(DcirConfig.micro()).eval().double()
    randomize_(m, seed=9)
    for mod in m.modules():
        if isinstance(mod, nn.BatchNorm2d):
            mod.running_mean.normal_(0, 0.3)
            mod.running_var.uniform_(0.5, 2.0)

    def fold(conv, bn):
        s = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        W = conv.weight * s.view(-1, 1, 1, 1)
        b = (conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean))
        return W, (b - bn.running_mean) * s + bn.bias

    x = torch.randn(1, 64, 9, 11, dtype=torch.float64)
    cm = m.decode_head_depth_restoration.fpn_convs[0]
    W, b = fold(cm.conv, cm.bn)
    with torch.no_grad():
        e = maxabs(cm(x), F.relu(F.conv2d(x, W, b, padding=1)))
    check(e < 1e-12, f"ConvModule conv+BN folded == unfolded (max|d| {e:.1e})")
    ce = m.fusion_1.channel_emb
    X = torch.randn(1, 128, 5, 6, dtype=torch.float64)
    W3, b3 = fold(ce.channel_embed[3], ce.channel_embed[4])
    sn = ce.norm.weight / torch.sqrt(ce.norm.running_var + ce.norm.eps)
    tn = ce.norm.bias - ce.norm.running_mean * sn
    Wr = ce.residual.weight * sn.view(-1, 1, 1, 1)
    W3f, b3f = W3 * sn.view(-1, 1, 1, 1), b3 * sn + tn
    with torch.no_grad():
        e0 = ce.channel_embed[2](ce.channel_embed[1](ce.channel_embed[0](X)))
        folded = F.conv2d(X, Wr) + F.conv2d(e0, W3f, b3f)
        e = maxabs(ce(X), folded)
    check(e < 1e-12, f"ChannelEmbed with outer BN folded into residual and .3 == unfolded (max|d| {e:.1e})")
    pe = m.backbone_xyz_branch.patch_embed
    d = torch.rand(1, 1, 30, 42, dtype=torch.float64)
    with torch.no_grad():
        t1, _, _ = pe(d.repeat(1, 3, 1, 1))
        W1 = pe.proj.weight.sum(1, keepdim=True)
        y = F.conv2d(F.pad(d, (0, 2, 0, 2)), W1, pe.proj.bias, stride=4)
        t2 = pe.norm(y.flatten(2).transpose(1, 2))
    check(maxabs(t1, t2) < 1e-12, f"depth patch embed folded to 1 input channel == repeat x3 (max|d| {maxabs(t1, t2):.1e})")


def check_loss():
    section("loss (docs/design.md#training-loss)")
    torch.manual_seed(10)
    B, H, W = 2, 48, 64
    gt = 0.5 + torch.rand(B, 1, H, W, dtype=torch.float64)
    Dr = gt + 0.05 * torch.randn_like(gt)
    D0 = gt + 0.1 * torch.randn_like(gt)
    obj = (torch.rand(B, 1, H, W) > 0.5).double()
    l1, parts = dcirnet_loss(Dr, D0, gt, obj, intrinsics=intrinsics_dreds(H, W), return_parts=True)
    check(bool(torch.isfinite(l1)) and float(l1) > 0, f"DREDS loss finite: {float(l1):.6f} {parts}")
    l0 = dcirnet_loss(gt, gt, gt, obj, intrinsics=intrinsics_dreds(H, W))
    check(abs(float(l0)) < 1e-12, f"loss(P=GT) = {float(l0):.1e}")
    le = dcirnet_loss(Dr, D0, gt, torch.zeros_like(obj), intrinsics=intrinsics_dreds(H, W))
    check(bool(torch.isfinite(le)), f"empty object mask guarded: {float(le):.6f}")
    K = torch.tensor([[910.0, 0, 640.0], [0, 910.0, 360.0], [0, 0, 1]], dtype=torch.float64)
    gt2 = gt * (torch.rand(B, 1, H, W) > 0.1)
    valid = (gt2 >= 0.01).double()
    l2 = dcirnet_loss(Dr, D0, gt2, obj, valid=valid, intrinsics=intrinsics_transcg(K, H, W))
    check(bool(torch.isfinite(l2)), f"TransCG loss finite with GT holes: {float(l2):.6f}")
    l3 = dcirnet_loss(Dr, D0, gt2, obj, valid=torch.zeros_like(valid), intrinsics=intrinsics_transcg(K, H, W))
    check(bool(torch.isfinite(l3)) and float(l3) == 0.0, f"no valid GT at all: loss {float(l3)}")
    Dr.requires_grad_(True)
    dcirnet_loss(Dr, D0, gt2, obj, valid=valid, intrinsics=intrinsics_transcg(K, H, W)).backward()
    check(bool(torch.isfinite(Dr.grad).all()), "loss gradient finite")


def check_export():
    section("export / load round trip (dcirnet/1)")
    torch.manual_seed(11)
    cfg = DcirConfig.micro()
    m = DcirNet(cfg)
    randomize_(m, seed=12)
    with tempfile.TemporaryDirectory() as td:
        p = os.path.join(td, "w.safetensors")
        written = save_dcirnet_safetensors(m, cfg, p, dtype="f16")
        from safetensors import safe_open
        with safe_open(p, framework="pt") as f:
            meta = f.metadata()
            dts = {str(f.get_tensor(k).dtype) for k in f.keys()}
            idx_dt = f.get_tensor("backbone_rgb_branch.layers.0.blocks.0.attn.relative_position_index").dtype
            nbt = f.get_tensor("refine.neck_fuse.bn.num_batches_tracked")
        check(meta["format"] == "dcirnet/1" and DcirConfig.from_json(meta["dcirnet.config"]) == cfg,
              f"metadata format/config ok: {meta['dcirnet.config']}")
        check(dts == {"torch.float16", "torch.int64"} and idx_dt == torch.int64 and nbt.dtype == torch.int64,
              f"f16 export keeps int64 buffers int64 (dtypes {sorted(dts)}, num_batches_tracked shape {tuple(nbt.shape)})")
        m2, cfg2, _ = load_dcirnet_safetensors(p, torch.float64)
        sd2 = m2.state_dict()
        ok = all(torch.equal(sd2[k], v.to(sd2[k].dtype)) for k, v in written.items())
        check(ok and cfg2 == cfg, "load_dcirnet_safetensors returns the f16-rounded weights upcast")
        check("dcirnet.net_size" not in meta, "no dcirnet.net_size unless the training size is given")
        save_dcirnet_safetensors(m, cfg, p, net_size=(240, 320))
        with safe_open(p, framework="pt") as f:
            size = f.metadata().get("dcirnet.net_size")
        check(size == '{"height":240,"width":320}', f"dcirnet.net_size written: {size}")
    # official-format Swin dict (keys layers.{i}.downsample, plus attn_mask/norm/head) into both branches
    import timm
    tm = timm.create_model("swin_tiny_patch4_window7_224", pretrained=False)
    randomize_(tm, seed=13)
    off = {}
    for k, v in tm.state_dict().items():
        mm = re.match(r"layers\.(\d+)\.downsample\.(.*)$", k)
        off[f"layers.{int(mm.group(1)) - 1}.downsample.{mm.group(2)}" if mm else k.replace("head.fc.", "head.")] = v
    off["layers.0.blocks.1.attn_mask"] = torch.zeros(64, 49, 49)
    model = DcirNet(DcirConfig.paper())
    rep = load_backbone_weights(model, {"model": off})
    both = all(torch.equal(model.backbone_xyz_branch.state_dict()[k], model.backbone_rgb_branch.state_dict()[k])
               for k in model.backbone_rgb_branch.state_dict() if not re.match(r"norm\d", k))
    check(rep["source"] == "official" and both and
          sorted({k for k, _ in rep["skipped"]}) == ["head.bias", "head.weight", "layers.0.blocks.1.attn_mask",
                                                      "norm.bias", "norm.weight"],
          f"official-format dict loads into both branches; skipped {sorted({k for k, _ in rep['skipped']})}")
    # SwinDRNet-style dict
    m3 = DcirNet(DcirConfig.paper())
    sdr = {k: v for k, v in model.state_dict().items() if k.startswith("backbone_")}
    sdr["decode_head_confidence.conv_seg.weight"] = torch.zeros(2, 512, 1, 1)
    rep3 = load_backbone_weights(m3, {"model_state_dict": sdr}, verbose=False)
    check(rep3["source"] == "swindrnet" and not rep3["missing"] and
          len(rep3["loaded"]) == len([k for k in sdr if k.startswith("backbone_")]),
          f"SwinDRNet-style dict: loaded {len(rep3['loaded'])}, skipped {[k for k, _ in rep3['skipped']]}")


def check_goldens():
    section("committed goldens reproduce (tests/golden)")
    import hashlib
    from safetensors import safe_open
    gdir = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tests", "golden")
    wpath = os.path.join(gdir, "tiny_weights.safetensors")
    if not os.path.exists(wpath):
        print("  info  no goldens yet (run make_goldens.py)")
        return
    wsha = hashlib.sha256(open(wpath, "rb").read()).hexdigest()
    m64, cfg, meta = load_dcirnet_safetensors(wpath, torch.float64)
    check(cfg == DcirConfig.tiny() and meta["format"] == "dcirnet/1", "tiny_weights.safetensors: dcirnet/1, tiny config")
    with safe_open(wpath, framework="pt") as f:
        dts = {str(f.get_tensor(k).dtype) for k in f.keys()}
        g3 = f.get_tensor("refine.cspn.weight3x3.conv.1.conv.bn.weight")
    check(dts == {"torch.float16", "torch.int64"} and bool((g3.abs() > 0.1).all()),
          f"weights stored f16/int64 ({sorted(dts)}); affinity heads' 2nd BN gamma non-zero "
          f"(min |gamma| {float(g3.abs().min()):.3f})")
    for fn in sorted(os.listdir(gdir)):
        if not re.match(r"tiny_\d+x\d+\.safetensors$", fn):
            continue
        with safe_open(os.path.join(gdir, fn), framework="pt") as f:
            gm = f.metadata()
            t = {k: f.get_tensor(k) for k in f.keys()}
        with torch.no_grad():
            _, _, aux = m64(t["rgb"].double(), t["depth_raw"].double(), return_aux=True)
        worst = max(maxrel(t[k], aux[k].float()) for k in t if k not in ("rgb", "depth_raw"))
        check(gm.get("weights_sha256") == wsha and worst <= 1e-7,
              f"{fn}: {len(t) - 2} outputs recomputed in f64 match the stored f32 (max rel {worst:.1e}); "
              f"weights sha256 matches")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the timm / torchvision comparisons")
    args = ap.parse_args()
    steps = [check_param_counts, check_config_and_names, check_swin_semantics, check_resize_and_pool_formulas, check_refine_and_fusion,
             check_folding, check_loss, check_export, check_goldens]
    if not args.quick:
        steps += [check_timm, check_torchvision]
    for s in steps:
        try:
            s(args.quick) if s in (check_timm, check_torchvision) else s()
        except Exception:
            traceback.print_exc()
            FAILURES.append(f"{s.__name__} raised")
    print()
    if FAILURES:
        print(f"{len(FAILURES)} FAILURE(S):")
        for f in FAILURES:
            print("  - " + f)
        return 1
    print("all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
