#!/usr/bin/env python3
"""Reference side of `cargo xtask parity`: seeded random weights for a configuration and the
reference's outputs at the given sizes, for the engine to compare against in the same run.

    .venv-ref/bin/python xtask/reference/parity.py --config paper --sizes 224x224,240x320,126x224 --out target/parity

Writes {config}_weights.safetensors (float32, `dcirnet/1` format) and {config}_{H}x{W}.safetensors
(inputs and every named intermediate, computed in float64 and stored as float32; the metadata also
holds the float32 reference's own error per tensor). Uses the golden generator's weights and inputs.
"""
from __future__ import annotations

import argparse
import os
import sys

import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from dcirnet_ref import CONFIG_KEY, DcirConfig  # noqa: E402
from dcirnet_ref.export import load_dcirnet_safetensors, save_dcirnet_safetensors, save_safetensors  # noqa: E402
from make_goldens import OUTPUTS, SEED, calibrate, golden_weights, make_inputs, rel_err  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="paper")
    ap.add_argument("--sizes", default="224x224,240x320,126x224")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    cfg = DcirConfig.preset(args.config)
    wpath = os.path.join(args.out, f"{args.config}_weights.safetensors")
    if not os.path.exists(wpath):
        model = golden_weights(cfg, SEED).double()
        crgb, cdep = make_inputs(112, 144, SEED)
        calibrate(model, crgb.double(), cdep.double())
        save_dcirnet_safetensors(model.float(), cfg, wpath, dtype="f32")
        print(f"wrote {wpath}", flush=True)
    m64, _, _ = load_dcirnet_safetensors(wpath, torch.float64)
    m32, _, _ = load_dcirnet_safetensors(wpath, torch.float32)
    for si, size in enumerate(args.sizes.split(",")):
        H, W = (int(v) for v in size.split("x"))
        rgb, dep = make_inputs(H, W, SEED + 101 + si)
        with torch.no_grad():
            _, _, a64 = m64(rgb.double(), dep.double(), return_aux=True)
            _, _, a32 = m32(rgb, dep, return_aux=True)
        tensors = {"rgb": rgb.contiguous(), "depth_raw": dep.contiguous()}
        meta = {"format": "dcirnet-golden/1", CONFIG_KEY: cfg.to_json(), "input_size": f"{H}x{W}"}
        for n in OUTPUTS:
            tensors[n] = a64[n].float().contiguous()
            meta[f"f32_rel_err.{n}"] = f"{rel_err(a32[n], a64[n]):.3e}"
        path = os.path.join(args.out, f"{args.config}_{H}x{W}.safetensors")
        save_safetensors(tensors, path, meta)
        print(f"wrote {path}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
