#!/usr/bin/env python3
"""Writes the committed test goldens of the Rust engine into tests/golden/ (CI has no torch).

    .venv-ref/bin/python xtask/reference/make_goldens.py [--out tests/golden] [--no-notes]

Files:
  tiny_weights.safetensors   tiny config, seeded random weights that exercise every term
                             (BN stats, RPB std 0.5, non-zero gamma on the affinity heads' 2nd BN),
                             float tensors stored as float16, int64 buffers as int64; `dcirnet/1` format.
  tiny_{H}x{W}.safetensors   inputs `rgb` [1,3,H,W] (k/255) and `depth_raw` [1,1,H,W] (metres, holes = 0)
                             and the named intermediates, computed in FLOAT64 from the f16 weights upcast
                             and the f32 inputs, stored as float32.
The script prints, per tensor, its shape, std and the float32-vs-float64 error of the reference
itself (max|f32 - f64| / max|f64|), and writes that table into NOTES.md.  Deterministic: two runs
give byte-identical files.
"""
from __future__ import annotations

import argparse
import hashlib
import math
import os
import sys

import torch
import torch.nn as nn
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, HERE)
from dcirnet_ref import CONFIG_KEY, DcirConfig, DcirNet  # noqa: E402
from dcirnet_ref.export import load_dcirnet_safetensors, save_dcirnet_safetensors, save_safetensors  # noqa: E402

torch.set_num_threads(2)
torch.use_deterministic_algorithms(True)

SEED = 20250611
SIZES = [(224, 224), (240, 320), (126, 224)]
# named outputs stored in every golden, in this order
OUTPUTS = ([f"F_rgb_{i}" for i in range(4)] + [f"F_dep_{i}" for i in range(4)]
           + [f"fusion_{i}.{n}" for i in range(4) for n in ("A_rgb", "A_dep")]
           + [f"P_{i}" for i in range(4)]
           + ["F_dec", "D0", "G", "phi", "beta", "M", "L", "alpha", "D_ref"])
# G ([1,16,H,W]) is the largest map; store it only where the total stays small (see --g-sizes)
G_SIZES_DEFAULT = "224x224,126x224"
HEAD_LOGIT_STD = 1.5   # std of the convmask / convck / convct logits
AFFINITY_BN_BIAS = 1.5 # mean of beta of the affinity heads' second BN
D0_STD = 0.15          # std (m) of the coarse depth D0 around conv_seg's bias 0.9 m


# ------------------------------------------------------------------------------------------ weights
def golden_weights(cfg: DcirConfig, seed: int) -> DcirNet:
    """Seeded random weights with O(1) activations through the whole net.

    Linear/conv: N(0,1)/sqrt(fan_in) (x sqrt(2) before a ReLU/SiLU/GELU);  biases N(0, 0.1);
    LayerNorm: weight 1 + 0.1 N, bias 0.1 N;  RPB tables N(0, 0.5²);
    BatchNorm: weight U(0.5, 1.5), bias N(0, 0.2²), running_mean N(0, 0.2²), running_var U(0.5, 2),
               num_batches_tracked = seeded integer (ignored by the engine);
    conv_seg: weight 0.3 N/sqrt(fan_in), bias 0.9 (D0 around 0.9 m).
    """
    g = torch.Generator().manual_seed(seed)
    model = DcirNet(cfg)

    def randn(shape):
        return torch.randn(shape, generator=g, dtype=torch.float64)

    def rand(shape, lo, hi):
        return lo + (hi - lo) * torch.rand(shape, generator=g, dtype=torch.float64)

    gain_names = ("mlp.fc1", "channel_embed.1")          # followed by GELU / ReLU
    with torch.no_grad():
        for mname, mod in model.named_modules():
            if isinstance(mod, (nn.Linear, nn.Conv2d)):
                fan_in = mod.weight[0].numel()
                gain = 1.0
                if any(s in mname for s in gain_names):
                    gain = math.sqrt(2.0)
                w = gain * randn(mod.weight.shape) / math.sqrt(fan_in)
                if mname.endswith("conv_seg"):
                    w = 0.3 * randn(mod.weight.shape) / math.sqrt(fan_in)
                mod.weight.copy_(w)
                if mod.bias is not None:
                    b = 0.1 * randn(mod.bias.shape)
                    if mname.endswith("conv_seg"):
                        b = torch.full(mod.bias.shape, 0.9, dtype=torch.float64)
                    mod.bias.copy_(b)
            elif isinstance(mod, nn.LayerNorm):
                mod.weight.copy_(1 + 0.1 * randn(mod.weight.shape))
                mod.bias.copy_(0.1 * randn(mod.bias.shape))
            elif isinstance(mod, nn.BatchNorm2d):
                n = mod.num_features
                mod.weight.copy_(rand((n,), 0.5, 1.5))
                mod.bias.copy_(0.2 * randn((n,)))
                mod.running_mean.copy_(0.2 * randn((n,)))
                mod.running_var.copy_(rand((n,), 0.5, 2.0))
                mod.num_batches_tracked.fill_(int(torch.randint(1, 100000, (1,), generator=g)))
            if hasattr(mod, "relative_position_bias_table"):
                t = mod.relative_position_bias_table
                t.copy_(0.5 * randn(t.shape))
        # affinity heads: the second BN (gamma != 0, so K is not the identity) gets a positive bias,
        # so most neighbour affinities are positive as in a trained CSPN, some negative.  With
        # zero-mean affinities the kernels' abs-sum reaches 3 and 12 steps blow holes up to ~150 m.
        for k in cfg.cspn_kernels:
            bn = getattr(model.refine.cspn, f"weight{k}x{k}").conv[1].conv.bn
            bn.bias.copy_(AFFINITY_BN_BIAS + 0.2 * randn(bn.bias.shape))
    return model


def conv_bn_pairs(model: DcirNet):
    """(conv, target std of its output) for every conv feeding a BatchNorm, plus the output heads."""
    from dcirnet_ref.decoder import ConvModule
    from dcirnet_ref.fusion import CBS, ChannelEmbed
    from dcirnet_ref.refine import Basic2d
    pairs = []
    for name, mod in model.named_modules():
        if isinstance(mod, (CBS, ConvModule)):
            pairs.append((name + ".conv", mod.conv, 1.0))
        elif isinstance(mod, Basic2d):
            if hasattr(mod.conv, "bn"):
                pairs.append((name + ".conv.conv", mod.conv.conv, 1.0))
            else:                               # sigmoid / softmax logits
                pairs.append((name + ".conv.conv", mod.conv.conv, HEAD_LOGIT_STD))
        elif isinstance(mod, ChannelEmbed):
            pairs.append((name + ".channel_embed.3", mod.channel_embed[3], 1.0))
    pairs.append(("decode_head_depth_restoration.conv_seg", model.decode_head_depth_restoration.conv_seg,
                  D0_STD))
    return pairs


class _StopForward(Exception):
    pass


def _forward_after_backbones(model: DcirNet, Fr, Fd, rgb, dep):
    """DcirNet.forward from the stage outputs on (the backbones hold no calibrated layer)."""
    H, W = rgb.shape[2:]
    P = [f(Fr[i], Fd[i]) for i, f in enumerate(model.fusions())]
    F_dec, D0 = model.decode_head_depth_restoration(P, (H, W))
    return model.refine(F_dec, rgb, D0, dep)


def calibrate(model: DcirNet, rgb: torch.Tensor, dep: torch.Tensor) -> None:
    """LSUV-style, one layer at a time in execution order: rescale each conv that feeds a BN (and each
    output head) so that its output std on one calibration input is the target (1 before a BN).
    BN running stats stay random (var in [0.5, 2], mean N(0, 0.2²)), so BN is far from the identity
    while activations stay O(1).  Each step runs the net only up to the layer being calibrated."""
    pairs = conv_bn_pairs(model)
    stats, order = {}, []
    stop_at = [None]

    def hook(name):
        def f(m, i, o):
            stats[name] = float(o.std())
            if name not in order:
                order.append(name)
            if stop_at[0] == name:
                raise _StopForward
        return f

    hooks = [conv.register_forward_hook(hook(name)) for name, conv, _ in pairs]
    by_name = {name: (conv, target) for name, conv, target in pairs}
    model.eval()
    with torch.no_grad():
        Fr = model.backbone_rgb_branch(rgb)
        Fd = model.backbone_xyz_branch(dep.repeat(1, 3, 1, 1))
        _forward_after_backbones(model, Fr, Fd, rgb, dep)
        for name in list(order):
            stop_at[0] = name
            try:
                _forward_after_backbones(model, Fr, Fd, rgb, dep)
            except _StopForward:
                pass
            conv, target = by_name[name]
            s = target / stats[name]
            conv.weight.mul_(s)
            if conv.bias is not None and not name.endswith("conv_seg"):
                conv.bias.mul_(s)
    for h in hooks:
        h.remove()


# ------------------------------------------------------------------------------------------- inputs
def make_inputs(H: int, W: int, seed: int):
    """rgb: smooth random colour field + hard-edged rectangles + fine noise, quantised to k/255.
    depth_raw: tilted plane (0.8-1.35 m) + boxes in 0.4-1.4 m, rounded to mm; holes = 0 on a
    'glass' box, a specular streak and ~2% scattered pixels."""
    g = torch.Generator().manual_seed(seed)

    def rand(*shape):
        return torch.rand(shape, generator=g, dtype=torch.float64)

    coarse = rand(1, 3, max(2, H // 24), max(2, W // 24))
    img = F.interpolate(coarse, size=(H, W), mode="bicubic", align_corners=False)
    yy, xx = torch.meshgrid(torch.linspace(0, 1, H, dtype=torch.float64),
                            torch.linspace(0, 1, W, dtype=torch.float64), indexing="ij")
    img = 0.6 * img + 0.2 * (torch.sin(6.0 * xx + 3.0 * yy) * 0.5 + 0.5)
    depth = 0.8 + 0.35 * yy + 0.1 * (xx - 0.5)
    depth = depth.clone()
    boxes = []
    for _ in range(5):
        h = int(H * (0.12 + 0.25 * float(rand(1))))
        w = int(W * (0.10 + 0.25 * float(rand(1))))
        y0 = int((H - h) * float(rand(1)))
        x0 = int((W - w) * float(rand(1)))
        boxes.append((y0, x0, h, w))
        col = rand(3)
        img[0, :, y0:y0 + h, x0:x0 + w] = 0.3 * img[0, :, y0:y0 + h, x0:x0 + w] + 0.7 * col.view(3, 1, 1)
        d = 0.4 + 0.6 * float(rand(1))
        depth[y0:y0 + h, x0:x0 + w] = d + 0.1 * (yy[y0:y0 + h, x0:x0 + w] - yy[y0, x0])
    img = img + 0.03 * (rand(1, 3, H, W) - 0.5)
    rgb = torch.round(img.clamp(0, 1) * 255) / 255
    depth = torch.round(depth.clamp(0.4, 1.4) * 1000) / 1000
    hole = torch.zeros(H, W, dtype=torch.bool)
    y0, x0, h, w = boxes[0]                                          # a transparent object
    hole[y0 + h // 6:y0 + h - h // 6, x0 + w // 6:x0 + w - w // 6] = True
    y0, x0, h, w = boxes[1]                                          # a specular streak
    hole[y0:y0 + h, x0 + w // 2:x0 + w // 2 + max(1, w // 8)] = True
    hole |= rand(H, W) < 0.02                                        # sensor dropouts
    depth[hole] = 0.0
    return rgb.float(), depth.view(1, 1, H, W).float()


def input_seed(H: int, W: int, seed: int = SEED) -> int:
    """Seed of the golden input at HxW (the committed sizes keep their original seeds)."""
    if (H, W) in SIZES:
        return seed + 1 + SIZES.index((H, W))
    return seed + 1000 + 10007 * H + W


# ----------------------------------------------------------------------------------------- helpers
def sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def rel_err(a: torch.Tensor, ref: torch.Tensor) -> float:
    den = float(ref.abs().max())
    return float((a.double() - ref).abs().max()) / den if den > 0 else float((a.double() - ref).abs().max())


def update_notes(path: str, table: str) -> None:
    begin, end = "<!-- golden-table:begin -->", "<!-- golden-table:end -->"
    text = open(path).read() if os.path.exists(path) else "# Notes\n"
    block = f"{begin}\n{table}\n{end}"
    if begin in text and end in text:
        pre = text.split(begin)[0]
        post = text.split(end, 1)[1]
        text = pre + block + post
    else:
        text = text.rstrip("\n") + "\n\n## Golden tensors\n\n" + block + "\n"
    with open(path, "w") as f:
        f.write(text)


# -------------------------------------------------------------------------------------------- main
def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(REPO, "tests", "golden"))
    ap.add_argument("--g-sizes", default=G_SIZES_DEFAULT, help="sizes whose golden also stores G")
    ap.add_argument("--no-notes", action="store_true", help="do not rewrite the table in NOTES.md")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    g_sizes = {tuple(int(v) for v in s.split("x")) for s in args.g_sizes.split(",") if s}

    cfg = DcirConfig.tiny()
    wpath = os.path.join(args.out, "tiny_weights.safetensors")
    model = golden_weights(cfg, SEED).double()
    crgb, cdep = make_inputs(112, 144, SEED)          # calibration input (not one of the goldens)
    calibrate(model, crgb.double(), cdep.double())
    save_dcirnet_safetensors(model.float(), cfg, wpath, dtype="f16",
                             extra_metadata={"dcirnet.golden_seed": str(SEED)})
    wsha = sha256(wpath)
    # the reference runs on exactly what the engine reads: f16 weights upcast
    m64, cfg_r, _ = load_dcirnet_safetensors(wpath, torch.float64)
    m32, _, _ = load_dcirnet_safetensors(wpath, torch.float32)
    assert cfg_r == cfg
    print(f"wrote {wpath} ({os.path.getsize(wpath) / 1e6:.2f} MB, sha256 {wsha[:16]})")

    rows = []
    for si, (H, W) in enumerate(SIZES):
        rgb, dep = make_inputs(H, W, input_seed(H, W))
        with torch.no_grad():
            _, _, a64 = m64(rgb.double(), dep.double(), return_aux=True)
            _, _, a32 = m32(rgb, dep, return_aux=True)
        names = [n for n in OUTPUTS if n != "G" or (H, W) in g_sizes]
        tensors = {"rgb": rgb.contiguous(), "depth_raw": dep.contiguous()}
        meta = {"format": "dcirnet-golden/1", CONFIG_KEY: cfg.to_json(), "weights": "tiny_weights.safetensors",
                "weights_sha256": wsha, "input_size": f"{H}x{W}",
                "computed_in": "float64 from the float16 weights upcast and these float32 inputs; stored float32",
                "valid_pixels": str(int((dep > 1e-3).sum()))}
        print(f"\n{H}x{W}: valid depth pixels {int((dep > 1e-3).sum())}/{H * W}")
        print(f"  {'tensor':16s} {'shape':18s} {'std':>10s} {'max|ref|':>10s} {'f32 rel err':>12s}")
        for n in names:
            ref = a64[n]
            e = rel_err(a32[n], ref)
            std = float(ref.std())
            mx = float(ref.abs().max())
            tensors[n] = ref.float().contiguous()
            meta[f"f32_rel_err.{n}"] = f"{e:.3e}"
            rows.append((f"{H}x{W}", n, tuple(ref.shape), std, mx, e))
            print(f"  {n:16s} {str(tuple(ref.shape)):18s} {std:10.4f} {mx:10.4f} {e:12.3e}")
            if not math.isfinite(std) or std < 1e-3 or mx > 1e3:
                print(f"  WARNING: {n} is not O(1)")
        p = os.path.join(args.out, f"tiny_{H}x{W}.safetensors")
        save_safetensors(tensors, p, meta)
        print(f"  wrote {p} ({os.path.getsize(p) / 1e6:.2f} MB)")

    total = sum(os.path.getsize(os.path.join(args.out, f)) for f in os.listdir(args.out)
                if f.endswith(".safetensors"))
    print(f"\ntotal golden size {total / 1e6:.2f} MB")
    for f in sorted(os.listdir(args.out)):
        if f.endswith(".safetensors"):
            print(f"  {sha256(os.path.join(args.out, f))}  {f}")

    lines = ["| size | tensor | shape | std | max\\|ref\\| | f32 vs f64 max rel err |",
             "|---|---|---|---:|---:|---:|"]
    for size, n, shape, std, mx, e in rows:
        lines.append(f"| {size} | `{n}` | {list(shape)} | {std:.4f} | {mx:.4f} | {e:.2e} |")
    if not args.no_notes:
        update_notes(os.path.join(HERE, "NOTES.md"), "\n".join(lines))
        print("updated the golden table in", os.path.join(HERE, "NOTES.md"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
