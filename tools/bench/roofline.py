#!/usr/bin/env python3
"""Roofline plot (PNG) of the kernel families in a `las-vk profile --trace` file.

    pip install matplotlib
    las-vk profile --category chair --trace target/perf/profile.json
    python3 tools/bench/roofline.py target/perf/profile.json -o docs/roofline.png [--top 10]

Each family (the trace events' `cat`) is one point: arithmetic intensity = its FLOPs / bytes
moved (the dispatch cost model), throughput = FLOPs / summed GPU time; the marker area grows
with the family's share of GPU time. The roof is the device's measured FMA peak and copy
bandwidth, which the trace stores in `otherData` (omit `--no-peak` when profiling).
"""

import argparse
import json
import os
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("trace")
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--top", type=int, default=10, help="families with the most GPU time to plot")
    ap.add_argument("--title", default=None)
    args = ap.parse_args()
    with open(args.trace) as f:
        trace = json.load(f)
    other = trace.get("otherData", {})
    if "peak_fma_gflops" not in other:
        sys.exit(f"error: {args.trace} has no measured peak (profile without --no-peak)")
    peak, bw = other["peak_fma_gflops"], other["peak_copy_gbs"]
    fam = defaultdict(lambda: [0.0, 0.0, 0.0])  # us, flops, bytes
    for e in trace["traceEvents"]:
        if e.get("ph") != "X":
            continue
        v = fam[e["cat"]]
        v[0] += e["dur"]
        v[1] += e["args"]["flops"]
        v[2] += e["args"]["bytes"]
    total_us = sum(v[0] for v in fam.values())
    rows = sorted(((k, *v) for k, v in fam.items() if v[1] > 0 and v[2] > 0), key=lambda r: -r[1])[: args.top]

    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=120)
    ai = [10 ** (i / 20) for i in range(-60, 81)]
    ax.plot(ai, [min(peak, bw * x) for x in ai], "k-", lw=1.5, label=f"roof: {peak:.1f} GFLOP/s, {bw:.1f} GB/s")
    for name, us, flops, nbytes in rows:
        x, y = flops / nbytes, flops / (us * 1e3)
        share = us / total_us
        ax.scatter([x], [y], s=40 + 900 * share, alpha=0.6)
        ax.annotate(f"{name} ({100 * share:.0f}%, {100 * y / peak:.1f}% peak)", (x, y), fontsize=7,
                    xytext=(5, 3), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("arithmetic intensity (FLOP / byte)")
    ax.set_ylabel("GFLOP/s")
    ax.set_title(args.title or f"las-vk roofline: {other.get('device', '')}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    tmp = args.out + ".partial.png"
    fig.savefig(tmp)
    os.replace(tmp, args.out)
    print(f"{args.out}: {len(rows)} kernel families")


if __name__ == "__main__":
    main()
