#!/usr/bin/env python3
"""Reference side of `cargo xtask bench model` and `cargo xtask gpu-check`: the PyTorch reference
with the same weights as the engine, forward only (eval mode, no grad), timed at each size.

    OMP_WAIT_POLICY=PASSIVE .venv-ref/bin/python xtask/reference/bench_ref.py \
        --weights W.safetensors --sizes 224x224,240x320 --runs 3 --threads 2

Prints one JSON object per size (and mode): {"size": "HxW", "mode": ..., "first_s": ...,
"median_s": ..., "min_s": ..., "max_s": ...}.

`--device cuda --modes fp32,tf32,fp16` (gpu-check): fp32 with TF32 off, fp32 with TF32 on, and
fp16 autocast, timed with CUDA events after `--warmup` runs; each mode's output is compared with
the fp32 one ("err_vs_fp32": max |out - fp32| / max |fp32| of the refined depth). `--inputs DIR`
reads the frame of each size from DIR/HxW_rgb.npy (float32 [H, W, 3] in [0, 1]) and
DIR/HxW_depth.npy (float32 [H, W] metres) instead of drawing one, and with `--engine DIR` the
engine's output DIR/HxW_engine.npy is compared with the fp32 output as well ("engine_err").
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


def frame(size: str, h: int, w: int, inputs: str | None, gen: torch.Generator):
    if inputs is None:
        return torch.rand(1, 3, h, w, generator=gen), 0.3 + 1.2 * torch.rand(1, 1, h, w, generator=gen)
    import numpy as np

    rgb = np.load(os.path.join(inputs, f"{size}_rgb.npy"))
    depth = np.load(os.path.join(inputs, f"{size}_depth.npy"))
    return (torch.from_numpy(rgb).permute(2, 0, 1)[None].contiguous(),
            torch.from_numpy(depth)[None, None].contiguous())


def refined(out) -> torch.Tensor:
    """The refined depth D_ref of the reference's output (a tensor, or a tuple/dict holding it)."""
    if isinstance(out, torch.Tensor):
        return out
    if isinstance(out, dict):
        return out["D_ref"] if "D_ref" in out else next(iter(out.values()))
    return out[0]


def rel_err(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a.double().flatten(), b.double().flatten()
    return float((a - b).abs().max() / b.abs().max().clamp_min(1e-30))


def timed(model, rgb, depth, runs: int, warmup: int, device: str, mode: str):
    torch.backends.cuda.matmul.allow_tf32 = mode == "tf32"
    torch.backends.cudnn.allow_tf32 = mode == "tf32"
    autocast = torch.autocast(device_type=device, dtype=torch.float16, enabled=mode == "fp16")
    times = []
    out = None
    with torch.inference_mode(), autocast:
        for i in range(warmup + runs):
            if device == "cuda":
                start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
                start.record()
                out = model(rgb, depth)
                end.record()
                torch.cuda.synchronize()
                times.append(start.elapsed_time(end) / 1e3)
            else:
                t = time.perf_counter()
                out = model(rgb, depth)
                times.append(time.perf_counter() - t)
    warm = times[warmup:] if runs > 0 else times
    return refined(out).float(), times[0], warm


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", required=True)
    ap.add_argument("--sizes", default="224x224,240x320")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--modes", default="fp32", help="comma-separated: fp32, tf32, fp16")
    ap.add_argument("--inputs", default=None)
    ap.add_argument("--engine", default=None)
    args = ap.parse_args()
    if args.device == "cuda" and not torch.cuda.is_available():
        print("bench_ref.py: --device cuda but torch sees no CUDA device", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    model, _, _ = load_dcirnet_safetensors(args.weights)
    model = model.to(args.device)
    gen = torch.Generator().manual_seed(0)
    modes = args.modes.split(",")
    if "fp32" not in modes:
        modes.insert(0, "fp32")
    for size in args.sizes.split(","):
        h, w = (int(v) for v in size.split("x"))
        rgb, depth = frame(size, h, w, args.inputs, gen)
        rgb, depth = rgb.to(args.device), depth.to(args.device)
        base = None
        for mode in modes:
            out, first, warm = timed(model, rgb, depth, args.runs, args.warmup, args.device, mode)
            row = {"size": size, "mode": mode, "first_s": first, "median_s": statistics.median(warm),
                   "min_s": min(warm), "max_s": max(warm), "threads": torch.get_num_threads(),
                   "device": torch.cuda.get_device_name() if args.device == "cuda" else "cpu"}
            if mode == "fp32":
                base = out
                if args.engine is not None:
                    import numpy as np

                    engine = torch.from_numpy(np.load(os.path.join(args.engine, f"{size}_engine.npy")))
                    row["engine_err"] = rel_err(engine.flatten(), out.cpu().flatten())
            row["err_vs_fp32"] = rel_err(out.cpu(), base.cpu())
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
