#!/usr/bin/env python3
"""Reference side of `cargo xtask parity`: seeded O(1) weights for any config plus float64 outputs at
the requested sizes, written where the engine reads them (not committed).

    .venv-ref/bin/python xtask/reference/parity.py --config paper --sizes 224x224,240x320,126x224 --out target/parity

Writes `{name}_weights.safetensors` (`dcirnet/1`) and `{name}_{H}x{W}.safetensors` with `rgb`,
`depth_raw`, every named intermediate (float64 computed, float32 stored) and `f32_rel_err.<tensor>`
metadata, the same layout as tests/golden.  `name` is the preset name or the JSON file's stem.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from dcirnet_ref import CONFIG_KEY, DcirConfig  # noqa: E402
from dcirnet_ref.export import load_dcirnet_safetensors, save_dcirnet_safetensors, save_safetensors  # noqa: E402
import make_goldens as mg  # noqa: E402

torch.set_num_threads(2)

BACKBONE = [f"F_rgb_{i}" for i in range(4)] + [f"F_dep_{i}" for i in range(4)]


def _reusable(path: str, cfg: DcirConfig, want: dict) -> bool:
    if not os.path.exists(path):
        return False
    try:
        from safetensors import safe_open
        with safe_open(path, framework="pt") as f:
            meta = f.metadata() or {}
    except Exception:
        return False
    return (meta.get("format") == "dcirnet/1" and meta.get(CONFIG_KEY) == cfg.to_json()
            and all(meta.get(k) == v for k, v in want.items()))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="paper", help="paper|tiny|micro or a dcirnet.config JSON file")
    ap.add_argument("--sizes", default="224x224,240x320,126x224")
    ap.add_argument("--out", default="target/parity")
    ap.add_argument("--seed", type=int, default=mg.SEED)
    ap.add_argument("--dtype", choices=["f32", "f16"], default="f16", help="storage of the float weights")
    ap.add_argument("--outputs", choices=["all", "backbone"], default="all")
    ap.add_argument("--force", action="store_true", help="regenerate the weights even if reusable")
    ap.add_argument("--calib-size", default="112x144",
                    help="input size of the LSUV calibration (112x144 = make_goldens.py)")
    args = ap.parse_args()

    if args.config in ("paper", "tiny", "micro"):
        cfg, name = DcirConfig.preset(args.config), args.config
    else:
        with open(args.config) as f:
            cfg = DcirConfig.from_json(f.read())
        name = os.path.splitext(os.path.basename(args.config))[0]
    os.makedirs(args.out, exist_ok=True)
    t0 = time.time()
    wpath = os.path.join(args.out, f"{name}_weights.safetensors")
    wmeta = {"dcirnet.golden_seed": str(args.seed), "dcirnet.calib_size": args.calib_size,
             "dcirnet.storage": args.dtype}
    if _reusable(wpath, cfg, wmeta) and not args.force:
        print(f"reference: reusing {wpath} (same config, seed, calibration, dtype; --force regenerates)")
    else:
        model = mg.golden_weights(cfg, args.seed).double()
        ch, cw = (int(v) for v in args.calib_size.split("x"))
        crgb, cdep = mg.make_inputs(ch, cw, args.seed)
        mg.calibrate(model, crgb.double(), cdep.double())
        save_dcirnet_safetensors(model.float(), cfg, wpath, dtype=args.dtype, extra_metadata=wmeta)
        del model
        print(f"reference: wrote {wpath} ({os.path.getsize(wpath) / 1e6:.1f} MB) in {time.time() - t0:.0f} s")
    wsha = mg.sha256(wpath)
    m64, _, _ = load_dcirnet_safetensors(wpath, torch.float64)
    m32, _, _ = load_dcirnet_safetensors(wpath, torch.float32)

    for si, size in enumerate(s for s in args.sizes.split(",") if s):
        H, W = (int(v) for v in size.split("x"))
        rgb, dep = mg.make_inputs(H, W, mg.input_seed(H, W, args.seed))
        t1 = time.time()
        with torch.no_grad():
            if args.outputs == "backbone":
                a64 = dict(zip(BACKBONE, m64.backbone_rgb_branch(rgb.double()) +
                               m64.backbone_xyz_branch(dep.double().repeat(1, 3, 1, 1))))
                a32 = dict(zip(BACKBONE, m32.backbone_rgb_branch(rgb) +
                               m32.backbone_xyz_branch(dep.repeat(1, 3, 1, 1))))
            else:
                _, _, a64 = m64(rgb.double(), dep.double(), return_aux=True)
                _, _, a32 = m32(rgb, dep, return_aux=True)
        names = BACKBONE if args.outputs == "backbone" else [n for n in mg.OUTPUTS if n in a64]
        tensors = {"rgb": rgb.contiguous(), "depth_raw": dep.contiguous()}
        meta = {"format": "dcirnet-golden/1", CONFIG_KEY: cfg.to_json(),
                "weights": os.path.basename(wpath), "weights_sha256": wsha, "input_size": f"{H}x{W}",
                "computed_in": "float64 from the stored weights upcast and these float32 inputs; stored float32"}
        for n in names:
            tensors[n] = a64[n].float().contiguous()
            meta[f"f32_rel_err.{n}"] = f"{mg.rel_err(a32[n], a64[n]):.3e}"
        p = os.path.join(args.out, f"{name}_{H}x{W}.safetensors")
        save_safetensors(tensors, p, meta)
        print(f"reference: wrote {p} ({len(names)} outputs, {os.path.getsize(p) / 1e6:.1f} MB) "
              f"in {time.time() - t1:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
