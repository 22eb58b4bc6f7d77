"""Trains a DCIRNet (the reference model of `dcirnet_ref`) on a TransCG-layout data set on the CPU
and exports it to dcirnet safetensors (loss: docs/design.md#training-loss; recipe: notes/training.md).

    python train.py --data DIR --out assets/dcirnet-tiny.safetensors --minutes 100

Training runs on random crops at the native scale of the 240x320 protocol frames (same crop
window for the whole batch, so one set of intrinsics serves the normal term of the loss), with a
horizontal flip. The learning rate warms up linearly and then decays linearly to 0 over the time
budget, so a run of any length ends annealed. Every `--save-minutes` the model is exported (f16,
atomically) and a checkpoint for `--resume` is written next to it, with the masked RMSE of a few
test frames at full size printed for monitoring (the real evaluation is `dcirnet eval`).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import sys
import time
from pathlib import Path

import numpy as np
import torch
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dcirnet_ref.config import DcirConfig  # noqa: E402
from dcirnet_ref.export import save_dcirnet_safetensors  # noqa: E402
from dcirnet_ref.loss import dcirnet_loss, intrinsics_transcg  # noqa: E402
from dcirnet_ref.model import DcirNet  # noqa: E402

FRAME_H, FRAME_W = 240, 320          # the TransCG protocol size (docs/design.md#transcg)
RANGE = (0.3, 1.5)                    # TransCG depth range: raw outside is missing


# ----------------------------------------------------------------------------------------- data
def _png(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path))


def _nearest(a: np.ndarray, h: int, w: int) -> np.ndarray:
    """Nearest resize with floor(i*src/dst) indices, as the engine's readers do (cv2's INTER_NEAREST)."""
    if a.shape[:2] == (h, w):
        return a
    rows = (np.arange(h) * a.shape[0]) // h
    cols = (np.arange(w) * a.shape[1]) // w
    return a[rows][:, cols]


def _depth_m(path: Path, units: float) -> np.ndarray:
    d = _nearest(_png(path), FRAME_H, FRAME_W).astype(np.float32) / units
    d[~np.isfinite(d) | (d < RANGE[0]) | (d > RANGE[1])] = 0.0
    return d


def load_split(root: Path, split: str, limit: int = 0):
    """Every D435 sample of `split`: dict of uint8 rgb [N,H,W,3], float32 raw/gt [N,H,W], bool mask."""
    meta = json.loads((root / "metadata.json").read_text())
    frames = []
    for k in meta[split]:
        sdir = root / f"scene{k}"
        smeta = json.loads((sdir / "metadata.json").read_text())
        frames += [sdir / str(p) for p in smeta["D435_valid_perspective_list"]]
    if limit:
        frames = frames[:limit]
    rgb = np.stack([_nearest(_png(f / "rgb1.png")[..., :3], FRAME_H, FRAME_W) for f in frames])
    raw = np.stack([_depth_m(f / "depth1.png", 1000.0) for f in frames])
    gt = np.stack([_depth_m(f / "depth1-gt.png", 1000.0) for f in frames])
    mask = np.stack([_nearest(_png(f / "depth1-gt-mask.png"), FRAME_H, FRAME_W) != 0 for f in frames])
    K = np.load(root / "camera_intrinsics" / "1-camIntrinsics-D435.npy")
    return {"rgb": rgb, "raw": raw, "gt": gt, "mask": mask, "K": K, "n": len(frames)}


def batch(data, idx, y0, x0, h, w, flip):
    sl = (idx, slice(y0, y0 + h), slice(x0, x0 + w))
    rgb = torch.from_numpy(data["rgb"][sl]).permute(0, 3, 1, 2).float() / 255.0
    raw = torch.from_numpy(data["raw"][sl]).unsqueeze(1)
    gt = torch.from_numpy(data["gt"][sl]).unsqueeze(1)
    mask = torch.from_numpy(data["mask"][sl]).unsqueeze(1).float()
    if flip:
        rgb, raw, gt, mask = (t.flip(-1) for t in (rgb, raw, gt, mask))
    return rgb, raw, gt, mask


def crop_intrinsics(K, y0, x0, h, w, flip):
    fx, fy, cx, cy = intrinsics_transcg(K, FRAME_H, FRAME_W)
    cx, cy = cx - x0, cy - y0
    if flip:
        cx = (w - 1) - cx
    return fx, fy, cx, cy


# ------------------------------------------------------------------------------------- monitoring
@torch.no_grad()
def masked_rmse(model, data, n):
    """Mean over frames of the RMSE on transparent pixels with valid GT (TransCG's masked RMSE)."""
    model.eval()
    out = []
    for i in range(min(n, data["n"])):
        rgb, raw, gt, mask = batch(data, [i], 0, 0, FRAME_H, FRAME_W, False)
        d_ref, _ = model(rgb, raw)
        m = (mask > 0) & (gt >= 0.01)
        if m.any():
            out.append(float(((d_ref - gt)[m] ** 2).mean().sqrt()))
            out.append(float(((raw - gt)[m] ** 2).mean().sqrt()))
    model.train()
    a = np.array(out).reshape(-1, 2)
    return a[:, 0].mean(), a[:, 1].mean()


def export(model, cfg, out: Path, extra):
    tmp = out.with_name(out.name + ".tmp")
    # The crops are at the protocol frames' scale: the engine runs the model at that frame size.
    save_dcirnet_safetensors(model, cfg, str(tmp), dtype="f16", extra_metadata=extra,
                             net_size=(FRAME_H, FRAME_W))
    os.replace(tmp, out)


# ------------------------------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, type=Path, help="TransCG-layout root (e.g. cargo xtask synth)")
    ap.add_argument("--out", required=True, type=Path, help="output dcirnet safetensors (f16)")
    ap.add_argument("--config", default="tiny", help="preset: tiny | micro | paper")
    ap.add_argument("--minutes", type=float, default=100.0, help="time budget of the run")
    ap.add_argument("--crop", default="128x128", help="training crop HxW (<= 240x320)")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--lr", type=float, default=4e-4)
    ap.add_argument("--weight-decay", type=float, default=0.01)
    ap.add_argument("--warmup", type=int, default=200, help="warm-up iterations")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save-minutes", type=float, default=10.0)
    ap.add_argument("--resume", type=Path, help="checkpoint written by an earlier run")
    ap.add_argument("--limit", type=int, default=0, help="use only the first N training frames")
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = random.Random(args.seed)
    ch, cw = (int(v) for v in args.crop.split("x"))
    if not (0 < ch <= FRAME_H and 0 < cw <= FRAME_W):
        ap.error(f"--crop {args.crop} must fit in {FRAME_H}x{FRAME_W}")

    t_load = time.time()
    train = load_split(args.data, "train", args.limit)
    test = load_split(args.data, "test", 16)
    print(f"loaded {train['n']} train / {test['n']} test frames in {time.time() - t_load:.1f} s", flush=True)

    cfg = DcirConfig.preset(args.config)
    model = DcirNet(cfg).train()
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, betas=(0.9, 0.999), weight_decay=args.weight_decay)
    it, spent = 0, 0.0
    ckpt = args.out.with_suffix(".ckpt")
    if args.resume:
        state = torch.load(args.resume, map_location="cpu", weights_only=False)
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["opt"])
        it, spent = state["it"], state["spent"]
        rng.setstate(state["rng"])
        print(f"resumed at iteration {it}, {spent / 60:.1f} min spent", flush=True)

    budget = args.minutes * 60.0
    t0 = time.time() - spent
    last_save = time.time()
    losses = []
    while True:
        elapsed = time.time() - t0
        if elapsed >= budget:
            break
        frac = elapsed / budget
        lr = args.lr * min(1.0, (it + 1) / args.warmup) * (1.0 - frac)
        for g in opt.param_groups:
            g["lr"] = lr
        idx = rng.sample(range(train["n"]), args.batch)
        y0, x0 = rng.randrange(FRAME_H - ch + 1), rng.randrange(FRAME_W - cw + 1)
        flip = rng.random() < 0.5
        rgb, raw, gt, mask = batch(train, sorted(idx), y0, x0, ch, cw, flip)
        d_ref, d0 = model(rgb, raw)
        loss = dcirnet_loss(d_ref, d0, gt, mask, valid=gt >= 0.01,
                            intrinsics=crop_intrinsics(train["K"], y0, x0, ch, cw, flip))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
        it += 1
        if it % 25 == 0:
            print(f"it {it:6d}  {elapsed / 60:6.1f} min  lr {lr:.2e}  loss {np.mean(losses[-25:]):.4f}  "
                  f"{elapsed / it:.2f} s/it", flush=True)
        if time.time() - last_save >= args.save_minutes * 60.0:
            save(model, opt, cfg, args, it, time.time() - t0, rng, ckpt, test)
            last_save = time.time()
    save(model, opt, cfg, args, it, time.time() - t0, rng, ckpt, test)
    return 0


def save(model, opt, cfg, args, it, spent, rng, ckpt, test):
    extra = {"dcirnet.training": json.dumps({
        "data": "cargo xtask synth (TransCG layout)", "iterations": it, "minutes": round(spent / 60, 1),
        "crop": args.crop, "batch": args.batch, "lr": args.lr, "seed": args.seed,
        "loss": "docs/design.md#training-loss (TransCG masks)"}, separators=(",", ":"))}
    export(model, cfg, args.out, extra)
    tmp = ckpt.with_name(ckpt.name + ".tmp")
    torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "it": it, "spent": spent,
                "rng": rng.getstate()}, tmp)
    os.replace(tmp, ckpt)
    ours, raw = masked_rmse(model, test, 16)
    print(f"saved {args.out} at iteration {it}: transparent-mask RMSE on {test['n']} test frames "
          f"{ours:.4f} m (raw depth {raw:.4f} m)", flush=True)


if __name__ == "__main__":
    sys.exit(main())
