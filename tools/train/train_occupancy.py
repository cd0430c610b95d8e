#!/usr/bin/env python3
"""Trains the occupancy stage of the bundled model on `las-vk dataset procedural` output.

    pip install torch numpy safetensors
    las-vk dataset procedural --out data/procedural
    python3 tools/train/train_occupancy.py --data data/procedural --out models/occupancy.safetensors \\
        [--res 32] [--base 16] [--steps 20000] [--batch 16] [--threads 2] [--resume ckpt.pt]

The official recipe (las-diffusion.md section 8) on this repository's PyTorch U-Net
(tools/fixtures/make_occupancy_fixtures.py, official parameter names): occupancy target
2 * occ - 1 at resolution R, where a 128^3 cell is surface if |sdf| < 1/32 and the R^3 cell
is the max over its sub-cells; t ~ U(0, 1), x_t = alpha x0 + sigma eps, loss MSE(f(x_t,
log_snr, c, sc), x0); self-conditioning with probability 0.5; the text condition is the
shipped CLIP feature of the shape's category, replaced by "an object" with probability 0.1;
AdamW 1e-4, gradient clip 1.0, EMA 0.999. Resumable (--resume, checkpoint every
--save-every steps); logs the loss; exports the EMA weights as a las-vk model file.
"""

import argparse
import glob
import math
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F
from safetensors.torch import save_file

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "fixtures"))
from make_occupancy_fixtures import OccupancyUNet  # noqa: E402

CATEGORIES = ["chair", "table", "car", "airplane", "rifle"]
COND_DIR = os.path.join(HERE, "..", "..", "graph", "data", "conditioning")


def log_snr(t):
    return -torch.log(torch.expm1(1e-4 + 10 * t * t))


def load_occupancies(data, res):
    """(N, 1, res, res, res) targets in {-1, 1} and category indices, from the training lists."""
    xs, cats = [], []
    for ci, c in enumerate(CATEGORIES):
        lst = os.path.join(data, f"{c}_train.lst")
        if not os.path.exists(lst):
            continue
        for stem in open(lst).read().split():
            sdf = torch.from_numpy(np.load(os.path.join(data, c, stem + ".npy")))
            surf = (sdf.abs() < 1 / 32).float()[None, None]
            occ = F.max_pool3d(surf, sdf.shape[0] // res)[0]
            xs.append(occ * 2 - 1)
            cats.append(ci)
    if not xs:
        raise SystemExit(f"error: no training shapes under {data} (run `las-vk dataset procedural --out {data}`)")
    return torch.stack(xs), torch.tensor(cats)


def export(ema, args, path):
    meta = {"format": "las-vk model", "format_version": "1", "stage": "occupancy", "source": "tools/train/train_occupancy.py",
            "weights": "ema", "config.image_size": str(args.res), "config.base_channels": str(args.base),
            "config.attention_resolutions": ",".join(map(str, args.attention)), "config.with_attention": "true",
            "config.num_heads": str(args.heads), "config.use_text_condition": "true", "config.noise_schedule": "linear"}
    tensors = {k: v.detach().float().contiguous() for k, v in ema.state_dict().items()}
    tmp = path + ".partial"
    save_file(tensors, tmp, metadata=meta)
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--res", type=int, default=32)
    ap.add_argument("--base", type=int, default=16)
    ap.add_argument("--attention", type=int, nargs="*", default=[8])
    ap.add_argument("--heads", type=int, default=4)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resume")
    ap.add_argument("--save-every", type=int, default=500)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    x0_all, cats = load_occupancies(args.data, args.res)
    feats = torch.stack([torch.from_numpy(np.load(os.path.join(COND_DIR, f"{c}.npy")).astype(np.float32)) for c in CATEGORIES])
    uncond = torch.from_numpy(np.load(os.path.join(COND_DIR, "an_object.npy")).astype(np.float32))
    net = OccupancyUNet(args.res, args.base, args.attention, args.heads, True)
    ema = OccupancyUNet(args.res, args.base, args.attention, args.heads, True)
    ema.load_state_dict(net.state_dict())
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr)
    step = 0
    ckpt_path = args.out + ".train.pt"
    if args.resume:
        state = torch.load(args.resume)
        net.load_state_dict(state["net"])
        ema.load_state_dict(state["ema"])
        opt.load_state_dict(state["opt"])
        step = state["step"]
    print(f"{len(x0_all)} shapes at {args.res}^3, {sum(p.numel() for p in net.parameters()) / 1e6:.2f} M parameters", flush=True)
    t0 = time.time()
    while step < args.steps:
        idx = torch.randint(0, len(x0_all), (args.batch,))
        x0 = x0_all[idx]
        cond = feats[cats[idx]].clone()
        drop = torch.rand(args.batch) < 0.1
        cond[drop] = uncond
        t = torch.rand(args.batch)
        ls = log_snr(t)
        alpha, sigma = torch.sigmoid(ls).sqrt()[:, None, None, None, None], torch.sigmoid(-ls).sqrt()[:, None, None, None, None]
        xt = alpha * x0 + sigma * torch.randn_like(x0)
        sc = torch.zeros_like(x0)
        if torch.rand(()) < 0.5:
            with torch.no_grad():
                sc = net(xt, sc, ls, cond)
        loss = F.mse_loss(net(xt, sc, ls, cond), x0)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        with torch.no_grad():
            for pe, p in zip(ema.parameters(), net.parameters()):
                pe.mul_(0.999).add_(p, alpha=0.001)
        step += 1
        if step % 50 == 0 or step == args.steps:
            print(f"step {step} loss {loss.item():.4f} ({(time.time() - t0) / 60:.1f} min)", flush=True)
        if step % args.save_every == 0 or step == args.steps:
            torch.save({"net": net.state_dict(), "ema": ema.state_dict(), "opt": opt.state_dict(), "step": step}, ckpt_path)
            export(ema, args, args.out)
    print(f"done: {args.out} ({(time.time() - t0) / 60:.1f} min)")


if __name__ == "__main__":
    main()
