#!/usr/bin/env python3
"""Times a full two-stage LAS-Diffusion sample in PyTorch (CPU or CUDA), the reference for `las-vk sample`.

    pip install torch numpy safetensors ocnn==2.3.3
    python3 tools/bench/full_sample.py [--occupancy models/occupancy.safetensors]
        [--sdf models/sdf.safetensors] [--category chair] [--steps 50] [--sdf-steps 20]
        [--guidance 1] [--seed 0] [--threads 2] [--device cpu|cuda] [--json]
    python3 tools/bench/full_sample.py --official --cells target/perf/chair_cells_64.npy [...]

The official sampler on this repository's PyTorch networks (tools/fixtures: the occupancy U-Net
and the ocnn SDF U-Net, official parameter names), loaded from las-vk model files: occupancy
DDPM with self-conditioning, sign truncation for t < 0.7 and classifier-free guidance (the
unconditioned branch only when guidance != 1, as in the official code); the handoff (occupied
cells -> octree, ocnn's build on the CPU, then moved to the device); SDF DDPM on the leaves
with x0 clamped to [-1, 1]. Marching cubes is not timed (las-vk's mesh stage takes about 10 ms). Noise comes from torch.randn: this
times the work, it does not reproduce las-vk's samples. Prints a summary and, with --json, a
final line of JSON (stage times in ms).

--official: the official-size networks with PyTorch's default (random) init instead of model
files (occupancy R = 64, b = 32, attention 16 and 8, text; SDF b = 32), a workload for timing;
--cells: the SDF stage runs on these (N, 4) 64^3 cells instead of the occupancy output (random
occupancy weights give noise).
"""

import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch
from safetensors import safe_open

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..", "..")
sys.path.insert(0, os.path.join(HERE, "..", "fixtures"))
from make_occupancy_fixtures import OccupancyUNet, log_snr  # noqa: E402
from ocnn_unet import SdfUNet, build_octree  # noqa: E402
from torch_device import add_device_argument, select_device  # noqa: E402

COND_DIR = os.path.join(ROOT, "graph", "data", "conditioning")


def load_model(path, stage):
    with safe_open(path, "pt") as f:
        meta = f.metadata() or {}
        tensors = {k: f.get_tensor(k).float() for k in f.keys()}
    if meta.get("stage") != stage:
        sys.exit(f"error: {path} is a {meta.get('stage')!r} model, expected {stage!r}")
    return tensors, {k[len("config."):]: v for k, v in meta.items() if k.startswith("config.")}


def sig(v):
    return 1 / (1 + math.exp(-v))


def ddpm_coefficients(i, steps):
    t, tn = 1 - i / steps, max(0.0, 1 - (i + 1) / steps)
    ls, lsn = log_snr(t), log_snr(tn)
    c = -math.expm1(ls - lsn)
    a, an, sn = math.sqrt(sig(ls)), math.sqrt(sig(lsn)), math.sqrt(sig(-lsn))
    return t, tn, ls, float(an * (1 - c) / a), float(an * c), float(math.sqrt(sn * sn * c))


def sample(args, dev, occ, sdf_t, sdf_cfg, r, cond, uncond):
    """One whole sample; returns (cells, leaves, occupancy ms, handoff ms, sdf ms)."""
    d = dev.torch
    with torch.no_grad():
        dev.sync()
        t0 = time.perf_counter()
        x = torch.randn(1, 1, r, r, r, device=d)
        sc = torch.zeros_like(x)
        for i in range(args.steps):
            t, tn, ls, ca, cx, cn = ddpm_coefficients(i, args.steps)
            lt = torch.full((1,), ls, device=d)
            x0 = occ(x, sc, lt, cond)
            if args.guidance != 1:
                x0u = occ(x, sc, lt, uncond)
                x0 = x0u + args.guidance * (x0 - x0u)
            if t < 0.7:
                x0 = x0.sign()
            sc = x0
            x = ca * x + cx * x0
            if tn > 0:
                x = x + cn * torch.randn(x.shape, device=d)
        dev.sync()
        occ_ms = (time.perf_counter() - t0) * 1e3

        t0 = time.perf_counter()
        if args.cells:
            cells = np.load(args.cells).astype(np.int64)
            octree, depth = build_octree(cells, 64)
        else:
            idx = torch.nonzero(x[0, 0] > 0).cpu().numpy()
            if len(idx) == 0:
                sys.exit("error: the occupancy stage produced no occupied cell")
            cells = np.concatenate([np.zeros((len(idx), 1), np.int64), idx], 1)
            octree, depth = build_octree(cells, r)
        octree = octree.to(d)
        dev.sync()
        handoff_ms = (time.perf_counter() - t0) * 1e3
        sdf = SdfUNet(int(sdf_cfg["base_channels"]), depth)
        if sdf_t is not None:
            sdf.load_state_dict(sdf_t)
        sdf = sdf.eval().to(d)

        dev.sync()
        t0 = time.perf_counter()
        n = int(octree.nnum_nempty[depth]) if hasattr(octree, "nnum_nempty") else int(octree.nnum[depth])
        y = torch.randn(n, 1, device=d)
        for i in range(args.sdf_steps):
            _, tn, ls, ca, cx, cn = ddpm_coefficients(i, args.sdf_steps)
            x0 = sdf(y, torch.full((1,), ls, device=d), octree).clamp(-1, 1)
            y = ca * y + cx * x0
            if tn > 0:
                y = y + cn * torch.randn(y.shape, device=d)
        dev.sync()
        sdf_ms = (time.perf_counter() - t0) * 1e3
    return len(cells), n, occ_ms, handoff_ms, sdf_ms


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--occupancy", default=os.path.join(ROOT, "models", "occupancy.safetensors"))
    ap.add_argument("--sdf", default=os.path.join(ROOT, "models", "sdf.safetensors"))
    ap.add_argument("--category", default="chair")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--sdf-steps", type=int, default=20)
    ap.add_argument("--guidance", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1, help="whole samples to time (the best is reported)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--official", action="store_true", help="official-size networks, random init")
    ap.add_argument("--cells", help="(N, 4) .npy of 64^3 cells for the SDF stage")
    add_device_argument(ap)
    args = ap.parse_args()
    dev = select_device(args)
    torch.manual_seed(args.seed)

    if args.official:
        r, occ = 64, OccupancyUNet(64, 32, [16, 8], 4, True)
        sdf_t, sdf_cfg = None, {"base_channels": 32}
    else:
        occ_t, occ_cfg = load_model(args.occupancy, "occupancy")
        r = int(occ_cfg["image_size"])
        attn = [int(v) for v in occ_cfg.get("attention_resolutions", "").split(",") if v]
        occ = OccupancyUNet(r, int(occ_cfg["base_channels"]), attn, int(occ_cfg.get("num_heads", 4)), True)
        occ.load_state_dict(occ_t)
        sdf_t, sdf_cfg = load_model(args.sdf, "sdf")
    occ = occ.eval().to(dev.torch)
    cond = torch.from_numpy(np.load(os.path.join(COND_DIR, f"{args.category}.npy")).astype(np.float32))[None]
    uncond = torch.from_numpy(np.load(os.path.join(COND_DIR, "an_object.npy")).astype(np.float32))[None]
    cond, uncond = cond.to(dev.torch), uncond.to(dev.torch)

    runs = [sample(args, dev, occ, sdf_t, sdf_cfg, r, cond, uncond) for _ in range(max(1, args.repeat))]
    ncells, n, occ_ms, handoff_ms, sdf_ms = min(runs, key=lambda v: sum(v[2:]))
    total = occ_ms + handoff_ms + sdf_ms
    result = {"cells": ncells, "leaves": n, "ms_best": round(total, 1), "ms_all": [round(sum(v[2:]), 1) for v in runs], "occupancy_ms": round(occ_ms, 1), "handoff_ms": round(handoff_ms, 1),
              "sdf_ms": round(sdf_ms, 1), "total_ms": round(total, 1), "steps": args.steps,
              "sdf_steps": args.sdf_steps, "threads": args.threads, "device": dev.name, "torch": torch.__version__}
    print(f"torch {torch.__version__} {dev.name}: {args.category}, {args.steps} + {args.sdf_steps} "
          f"steps, R = {r}: {ncells} cells, {n} leaves; best of {len(runs)}: occupancy {occ_ms:.0f} ms, handoff {handoff_ms:.0f} ms, "
          f"sdf {sdf_ms:.0f} ms, total {total:.0f} ms")
    if args.json:
        print(json.dumps(result))


if __name__ == "__main__":
    main()
