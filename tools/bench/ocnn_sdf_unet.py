#!/usr/bin/env python3
"""Times one forward of the LAS sparse SDF U-Net on ocnn (CPU or CUDA), the reference for the Vulkan port.

    pip install torch numpy ocnn==2.3.3
    python3 tools/bench/ocnn_sdf_unet.py [--threads 2] [--repeat 3] [--base 32] [--device cpu|cuda] [--json]

Input: --cells (an (N, 4) .npy of occupied 64^3 cells), or the sphere shell of docs/spec-notes.md section 5 (64^3 voxel centres in
[-1, 1], |r - 0.6| < 1.5/32: 13,816 cells, 110,528 leaves at depth 7). Weights are random (the
timing does not depend on them), batch 1, eval mode under torch.no_grad(), float32. Prints a
human-readable summary and, with --json, a final line of JSON.
"""

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "fixtures"))
import ocnn  # noqa: E402
from ocnn_unet import SdfUNet, build_octree, check_keys  # noqa: E402
from torch_device import add_device_argument, select_device  # noqa: E402


def shell_cells(r0=64, radius=0.6, width=1.5 / 32):
    i = np.arange(r0)
    grid = np.stack(np.meshgrid(i, i, i, indexing="ij"), -1).reshape(-1, 3)
    c = (2 * grid + 1) / r0 - 1
    grid = grid[np.abs(np.linalg.norm(c, axis=1) - radius) < width]
    return np.concatenate([np.zeros((len(grid), 1), np.int64), grid], 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--base", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cells", help="(N, 4) int .npy of occupied 64^3 cells (batch, x, y, z) instead of the shell")
    add_device_argument(ap)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    dev = select_device(args)

    cells = np.load(args.cells).astype(np.int64) if args.cells else shell_cells()
    if not args.cells:
        assert len(cells) == 13816, len(cells)
    t0 = time.perf_counter()
    octree, depth = build_octree(cells, 64)
    build_ms = (time.perf_counter() - t0) * 1e3
    nodes = {d: int(octree.nnum_nempty[d]) for d in range(depth, depth - 5, -1)}
    assert depth == 7, depth
    if not args.cells:
        assert nodes[7] == 110528 and nodes[6] == 13816, nodes

    net = SdfUNet(args.base, depth).randomize(args.seed).eval()
    nparam = sum(p.numel() for p in net.parameters())
    if args.base == 32:
        check_keys()  # names, shapes and the 27.59 M count of the official checkpoint
    gen = torch.Generator().manual_seed(args.seed)
    x = torch.randn(nodes[depth], 1, generator=gen)
    t = torch.tensor([-3.1])  # one log-SNR value (batch 1)
    net, x, t, octree = net.to(dev.torch), x.to(dev.torch), t.to(dev.torch), octree.to(dev.torch)

    times = []
    with torch.no_grad():
        out = net(x, t, octree)  # warm-up
        assert out.shape == (nodes[depth], 1) and torch.isfinite(out).all()
        for _ in range(args.repeat):
            dev.sync()
            t0 = time.perf_counter()
            net(x, t, octree)
            dev.sync()
            times.append((time.perf_counter() - t0) * 1e3)

    result = {"leaves": nodes[depth], "nodes": nodes, "params": nparam, "base": args.base,
              "build_ms": round(build_ms, 1), "ms_best": round(min(times), 1),
              "ms_mean": round(statistics.mean(times), 1), "ms_all": [round(v, 1) for v in times], "threads": args.threads,
              "device": dev.name, "torch": torch.__version__, "ocnn": ocnn.__version__}
    print(f"ocnn {ocnn.__version__} / torch {torch.__version__} {dev.name}: base {args.base}, "
          f"{nparam / 1e6:.2f} M parameters, {nodes[depth]} leaves (N_d {nodes}); octree build "
          f"{build_ms:.0f} ms; forward best {min(times):.0f} ms, mean {statistics.mean(times):.0f} ms "
          f"over {args.repeat}")
    if args.json:
        print(json.dumps(result))


if __name__ == "__main__":
    main()
