"""Export DCIRNet weights to safetensors, and load Swin backbone checkpoints (docs/design.md#weights-format).

File format `dcirnet/1`: every state-dict entry is a tensor under its PyTorch name;
metadata holds `format` = "dcirnet/1" and `dcirnet.config` = DcirConfig.to_json(), and, when the
training size is known (`net_size`, `--net-size H W`), `dcirnet.net_size` = {"height":H,"width":W}:
the size the engine runs the model at by default.
Float tensors are stored as float32 (default) or float16 (`--dtype f16`); int64 buffers
(`relative_position_index`, `num_batches_tracked`) stay int64.

CLI:
    python -m dcirnet_ref.export --config tiny --out tiny.safetensors [--seed 0]
    python -m dcirnet_ref.export --config paper --checkpoint trained.pth --out paper.safetensors --dtype f16 --net-size 240 320
    python -m dcirnet_ref.export --config paper --backbone swin_tiny_patch4_window7_224.pth --out init.safetensors
(run from xtask/reference, or with xtask/reference on PYTHONPATH)
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from typing import Dict, Iterable, Mapping, Optional, Tuple

import torch

from .config import CONFIG_KEY, FORMAT, NET_SIZE_KEY, DcirConfig, net_size_json
from .model import DcirNet

_DTYPES = {"f32": torch.float32, "f16": torch.float16}


# ---------------------------------------------------------------------------------------- saving
def tensors_for_export(state_dict: Mapping[str, torch.Tensor], dtype: str = "f32") -> Dict[str, torch.Tensor]:
    if dtype not in _DTYPES:
        raise ValueError(f"dtype must be one of {sorted(_DTYPES)}")
    out = {}
    for k, v in state_dict.items():
        v = v.detach().cpu()
        if v.is_floating_point():
            v = v.to(_DTYPES[dtype])
        elif v.dtype != torch.int64:
            v = v.to(torch.int64)
        out[k] = v.contiguous().clone()
    return out


_ST_DTYPE = {torch.float32: "F32", torch.float16: "F16", torch.float64: "F64", torch.int64: "I64",
             torch.int32: "I32", torch.uint8: "U8", torch.bool: "BOOL"}


def save_safetensors(tensors: Mapping[str, torch.Tensor], path: str,
                     metadata: Optional[Dict[str, str]] = None) -> None:
    """Byte-deterministic safetensors writer.  (safetensors' own writer keeps the metadata in a Rust
    HashMap, whose order, and so the file bytes, changes from run to run.)  Tensors are sorted by
    name, metadata keys are sorted, the JSON header is space-padded to a multiple of 8 bytes."""
    header, chunks, off = {}, [], 0
    if metadata:
        header["__metadata__"] = {k: str(metadata[k]) for k in sorted(metadata)}
    for name in sorted(tensors):
        t = tensors[name].detach().cpu().contiguous()
        if t.dtype not in _ST_DTYPE:
            raise TypeError(f"{name}: unsupported dtype {t.dtype}")
        raw = t.view(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b""
        if t.dtype == torch.bool:
            raw = t.to(torch.uint8).view(-1).numpy().tobytes()
        header[name] = {"dtype": _ST_DTYPE[t.dtype], "shape": list(t.shape),
                        "data_offsets": [off, off + len(raw)]}
        chunks.append(raw)
        off += len(raw)
    h = json.dumps(header, separators=(",", ":")).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    if sys.byteorder != "little":
        raise RuntimeError("big-endian hosts are not supported")
    with open(path, "wb") as f:
        f.write(len(h).to_bytes(8, "little"))
        f.write(h)
        for c in chunks:
            f.write(c)


def save_dcirnet_safetensors(model_or_state: "DcirNet | Mapping[str, torch.Tensor]", cfg: DcirConfig,
                             path: str, dtype: str = "f32",
                             extra_metadata: Optional[Dict[str, str]] = None,
                             net_size: Optional[Tuple[int, int]] = None) -> Dict[str, torch.Tensor]:
    """Writes `path`; returns the tensors as written (e.g. f16-rounded). `net_size` (height,
    width) is the size the model was trained at, stored as `dcirnet.net_size`."""
    sd = model_or_state.state_dict() if isinstance(model_or_state, torch.nn.Module) else model_or_state
    _check_names(sd, cfg)
    tensors = tensors_for_export(sd, dtype)
    meta = {"format": FORMAT, CONFIG_KEY: cfg.to_json()}
    if net_size is not None:
        meta[NET_SIZE_KEY] = net_size_json(*net_size)
    if extra_metadata:
        meta.update(extra_metadata)
    save_safetensors(tensors, path, meta)
    return tensors


def _check_names(sd: Mapping[str, torch.Tensor], cfg: DcirConfig) -> None:
    ref = DcirNet(cfg).state_dict()
    missing = sorted(set(ref) - set(sd))
    unexpected = sorted(set(sd) - set(ref))
    bad = [k for k in ref if k in sd and tuple(ref[k].shape) != tuple(sd[k].shape)]
    if missing or unexpected or bad:
        raise ValueError(f"state dict does not match config: missing={missing[:5]} "
                         f"unexpected={unexpected[:5]} shape_mismatch={bad[:5]}")


def load_dcirnet_safetensors(path: str, dtype: torch.dtype = torch.float32) -> Tuple[DcirNet, DcirConfig, Dict[str, str]]:
    """Builds a DcirNet from a `dcirnet/1` file; float tensors are upcast to `dtype`."""
    from safetensors import safe_open
    with safe_open(path, framework="pt") as f:
        meta = f.metadata() or {}
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path}: metadata format is {meta.get('format')!r}, expected {FORMAT!r}")
        cfg = DcirConfig.from_json(meta[CONFIG_KEY])
        sd = {k: f.get_tensor(k) for k in f.keys()}
    model = DcirNet(cfg)
    sd = {k: (v.to(dtype) if v.is_floating_point() else v) for k, v in sd.items()}
    model.to(dtype).load_state_dict(sd, strict=True)
    return model.eval(), cfg, meta


# ---------------------------------------------------------------------------------------- loading
def unwrap_state_dict(obj) -> Dict[str, torch.Tensor]:
    """Official Swin: {'model': sd}; SwinDRNet release: {'model_state_dict': sd}; Lightning: {'state_dict': sd}."""
    if isinstance(obj, Mapping):
        for key in ("model", "model_state_dict", "state_dict"):
            if key in obj and isinstance(obj[key], Mapping):
                return dict(obj[key])
        return dict(obj)
    raise TypeError("checkpoint is not a mapping")


def load_checkpoint(path: str) -> Dict[str, torch.Tensor]:
    if path.endswith(".safetensors"):
        from safetensors.torch import load_file
        return load_file(path)
    return unwrap_state_dict(torch.load(path, map_location="cpu", weights_only=True))


_TIMM_DOWN = re.compile(r"^layers\.(\d+)\.downsample\.(.*)$")


def _swin_keys_to_ours(sd: Mapping[str, torch.Tensor]) -> Tuple[Dict[str, torch.Tensor], str]:
    """Official / timm ImageNet Swin state dict -> our branch names (without branch prefix)."""
    timm_style = any(k.startswith("layers.3.downsample.") for k in sd) or "head.fc.weight" in sd
    if not timm_style:
        return dict(sd), "official"
    out = {}
    for k, v in sd.items():
        m = _TIMM_DOWN.match(k)
        if m:   # timm's downsample opens stage i+1; ours closes stage i
            k = f"layers.{int(m.group(1)) - 1}.downsample.{m.group(2)}"
        out[k] = v
    return out, "timm"


def load_backbone_weights(model: DcirNet, state_dict: Mapping[str, torch.Tensor],
                          branches: Iterable[str] = ("rgb", "xyz"), verbose: bool = True) -> Dict[str, list]:
    """Loads ImageNet Swin (official `model` dict, or timm naming) or SwinDRNet
    (`backbone_rgb_branch.*` / `backbone_xyz_branch.*`) weights by name where shapes match.

    ImageNet weights go into every branch in `branches` (the depth branch gets the RGB-trained
    weights).  SwinDRNet weights go branch to branch.  Returns {'loaded', 'skipped', 'missing'}:
    loaded = target names, skipped = (source name, reason), missing = target names left as they were
    (norm0..3 for ImageNet weights).
    """
    sd = unwrap_state_dict(state_dict)
    swindr = any(k.startswith(("backbone_rgb_branch.", "backbone_xyz_branch.")) for k in sd)
    loaded, skipped = [], []
    targets = {}
    if swindr:
        src_kind = "swindrnet"
        for br in branches:
            pre = f"backbone_{br}_branch."
            targets[pre] = {k[len(pre):]: v for k, v in sd.items() if k.startswith(pre)}
        for k in sd:
            if not k.startswith(tuple(f"backbone_{b}_branch." for b in branches)):
                skipped.append((k, "not a backbone key"))
    else:
        ours, src_kind = _swin_keys_to_ours(sd)
        for br in branches:
            targets[f"backbone_{br}_branch."] = ours
    for pre, src in targets.items():
        branch = getattr(model, pre.rstrip("."))
        dst = branch.state_dict()
        used = set()
        with torch.no_grad():
            for k, v in src.items():
                if k not in dst:
                    if pre == next(iter(targets)) or swindr:
                        skipped.append((pre + k if swindr else k, "not in model"))
                    continue
                if tuple(dst[k].shape) != tuple(v.shape):
                    skipped.append((pre + k, f"shape {tuple(v.shape)} != {tuple(dst[k].shape)}"))
                    continue
                if k.endswith("relative_position_index") and not torch.equal(dst[k], v.to(dst[k].dtype)):
                    skipped.append((pre + k, "relative_position_index differs from ours"))
                    continue
                dst[k].copy_(v.to(dst[k].dtype))
                loaded.append(pre + k)
                used.add(k)
        branch.load_state_dict(dst)
    done = set(loaded)
    # relative_position_index is a fixed buffer, equal whether loaded or not: not reported
    missing = [pre + k for pre in targets for k in getattr(model, pre.rstrip(".")).state_dict()
               if pre + k not in done and not k.endswith("relative_position_index")]
    report = {"source": src_kind, "loaded": loaded, "skipped": skipped, "missing": missing}
    if verbose:
        print(f"load_backbone_weights: source={src_kind} loaded={len(loaded)} "
              f"skipped={len(skipped)} left_as_is={len(missing)}")
        for k, why in skipped[:20]:
            print(f"  skipped {k}: {why}")
        if len(skipped) > 20:
            print(f"  ... {len(skipped) - 20} more skipped")
        for k in missing[:20]:
            print(f"  not loaded (kept init): {k}")
        if len(missing) > 20:
            print(f"  ... {len(missing) - 20} more not loaded")
    return report


# ---------------------------------------------------------------------------------------- CLI
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="tiny",
                    help="preset (paper|tiny|micro) or path to a JSON file in the dcirnet.config schema")
    ap.add_argument("--checkpoint", help="full DcirNet state dict (.pth/.pt/.safetensors), loaded strictly")
    ap.add_argument("--backbone", help="ImageNet Swin or SwinDRNet checkpoint for the two backbones")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random init (no --checkpoint)")
    ap.add_argument("--dtype", choices=sorted(_DTYPES), default="f32")
    ap.add_argument("--out", required=True)
    ap.add_argument("--net-size", type=int, nargs=2, metavar=("H", "W"),
                    help="the size the model was trained at (dcirnet.net_size: the engine's default)")
    args = ap.parse_args(argv)

    if args.config in ("paper", "tiny", "micro"):
        cfg = DcirConfig.preset(args.config)
    else:
        with open(args.config) as f:
            cfg = DcirConfig.from_json(f.read())
    torch.manual_seed(args.seed)
    model = DcirNet(cfg)
    if args.checkpoint:
        sd = load_checkpoint(args.checkpoint)
        model.load_state_dict(sd, strict=True)
    if args.backbone:
        load_backbone_weights(model, load_checkpoint(args.backbone))
    save_dcirnet_safetensors(model, cfg, args.out, args.dtype,
                             net_size=tuple(args.net_size) if args.net_size else None)
    n = sum(p.numel() for p in model.parameters())
    print(f"wrote {args.out}: {len(model.state_dict())} tensors, {n} parameters, dtype {args.dtype}")
    print(f"{CONFIG_KEY} = {cfg.to_json()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
