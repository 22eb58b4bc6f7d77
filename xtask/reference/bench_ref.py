#!/usr/bin/env python3
"""Reference side of `cargo xtask bench model`: the PyTorch reference on the CPU with the same
weights as the engine, forward only (eval mode, no grad), timed at each size.

    OMP_WAIT_POLICY=PASSIVE .venv-ref/bin/python xtask/reference/bench_ref.py \
        --weights W.safetensors --sizes 224x224,240x320 --runs 3 --threads 2

Prints one JSON object per size: {"size": "HxW", "first_s": ..., "median_s": ..., "min_s": ...}.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dcirnet_ref.export import load_dcirnet_safetensors  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", required=True)
    ap.add_argument("--sizes", default="224x224,240x320")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    model, _, _ = load_dcirnet_safetensors(args.weights)
    gen = torch.Generator().manual_seed(0)
    for size in args.sizes.split(","):
        h, w = (int(v) for v in size.split("x"))
        rgb = torch.rand(1, 3, h, w, generator=gen)
        depth = 0.3 + 1.2 * torch.rand(1, 1, h, w, generator=gen)
        times = []
        with torch.inference_mode():
            for _ in range(args.runs + 1):
                t = time.perf_counter()
                model(rgb, depth)
                times.append(time.perf_counter() - t)
        warm = times[1:]
        print(json.dumps({"size": size, "first_s": times[0], "median_s": statistics.median(warm),
                          "min_s": min(warm), "threads": torch.get_num_threads()}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
