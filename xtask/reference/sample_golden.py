#!/usr/bin/env python3
"""The reference output of the bundled model on the bundled sample frame: what `dcirnet complete`
must give on it (tests/sample.rs compares the engine against this file under lavapipe).

    .venv-ref/bin/python xtask/reference/sample_golden.py \
        [--weights assets/dcirnet-tiny.safetensors] [--sample assets/sample] \
        [--out tests/golden/sample_completed.exr]

The frame runs at its own size (the command line's default), RGB/255 and depth = uint16/1000
metres (0 = missing), as `dcirnet complete` reads them; computed in float64 from the stored
(f16) weights; written as a one-channel float32 EXR, channel `Z`, like the command line's output.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np
import OpenEXR
import torch
from PIL import Image

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dcirnet_ref.export import load_dcirnet_safetensors  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", default="assets/dcirnet-tiny.safetensors")
    ap.add_argument("--sample", default="assets/sample")
    ap.add_argument("--out", default="tests/golden/sample_completed.exr")
    args = ap.parse_args()
    torch.set_num_threads(2)
    model, _, _ = load_dcirnet_safetensors(args.weights, dtype=torch.float64)
    rgb = np.asarray(Image.open(os.path.join(args.sample, "rgb.png")).convert("RGB"))
    depth = np.asarray(Image.open(os.path.join(args.sample, "depth.png"))).astype(np.float64) / 1000.0
    rgb_t = torch.from_numpy(rgb.astype(np.float64) / 255.0).permute(2, 0, 1)[None]
    depth_t = torch.from_numpy(depth)[None, None]
    with torch.inference_mode():
        d_ref, _ = model(rgb_t, depth_t)
    z = d_ref[0, 0].numpy().astype(np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    tmp = args.out + ".tmp"
    with OpenEXR.File(header, {"Z": z}) as f:
        f.write(tmp)
    os.replace(tmp, args.out)
    print(f"{args.out}: {z.shape[1]}x{z.shape[0]}, D_ref in [{z.min():.4f}, {z.max():.4f}] m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
