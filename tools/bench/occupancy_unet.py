#!/usr/bin/env python3
"""Times one forward of the occupancy U-Net in PyTorch (CPU or CUDA), the reference for the Vulkan port.

    pip install torch numpy
    python3 tools/bench/occupancy_unet.py [--threads 2] [--repeat 3] [--res 64] [--base 32] [--batch 2]
        [--device cpu|cuda] [--json]

The network is tools/fixtures/make_occupancy_fixtures.py's OccupancyUNet (the official
architecture, parameter names and shapes): by default the official category model (R = 64,
b = 32, attention at 16^3 and 8^3, 4 heads, text-conditioned), batch 2, random weights, eval
mode under torch.no_grad(), float32 (TF32 off on CUDA, so the arithmetic matches). Prints a
summary and, with --json, a final JSON line.
"""

import argparse
import json
import os
import statistics
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "fixtures"))
from make_occupancy_fixtures import OccupancyUNet  # noqa: E402
from torch_device import add_device_argument, select_device  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--res", type=int, default=64)
    ap.add_argument("--base", type=int, default=32)
    ap.add_argument("--attention", type=int, nargs="*", default=[16, 8])
    ap.add_argument("--heads", type=int, default=4)
    ap.add_argument("--batch", type=int, default=2)
    add_device_argument(ap)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    dev = select_device(args)
    torch.manual_seed(0)
    net = OccupancyUNet(args.res, args.base, args.attention, args.heads, True).eval()
    r, b = args.res, args.batch
    x = torch.randn(b, 1, r, r, r)
    sc = torch.randn(b, 1, r, r, r).clamp(-1, 1)
    ls = torch.linspace(-3, 3, b)
    cond = torch.randn(b, 768)
    net, x, sc, ls, cond = (v.to(dev.torch) for v in (net, x, sc, ls, cond))
    times = []
    with torch.no_grad():
        net(x, sc, ls, cond)  # warm-up
        for _ in range(args.repeat):
            dev.sync()
            t0 = time.perf_counter()
            net(x, sc, ls, cond)
            dev.sync()
            times.append((time.perf_counter() - t0) * 1e3)
    params = sum(p.numel() for p in net.parameters())
    print(f"PyTorch {torch.__version__} {dev.name}: occupancy U-Net R={r} b={args.base} batch {b} "
          f"({params / 1e6:.1f} M parameters): best {min(times):.1f} ms, median {statistics.median(times):.1f} ms")
    if args.json:
        print(json.dumps({"ms_best": min(times), "ms_median": statistics.median(times), "threads": args.threads,
                          "device": dev.name, "torch": torch.__version__, "batch": b, "res": r, "base": args.base}))


if __name__ == "__main__":
    main()
