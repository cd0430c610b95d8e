#!/usr/bin/env python3
"""Blend two exported models of the same layout: out = (1 - t) * A + t * B, tensor by tensor.

Two fine-tunes of one starting model can be averaged into a model between them (a "model
soup"); the bundled sketch model is one (models/README.md, recipe).

    python3 research/train/blend_weights.py A.safetensors B.safetensors --t 0.5 -o OUT.safetensors

Both files must hold the same tensor names with the same shapes and dtypes; the output keeps
A's metadata and is written to a temporary file and renamed.
"""
import argparse
import os
import sys

from safetensors import safe_open
from safetensors.torch import save_file


def fail(message):
    print(f"error: {message}", file=sys.stderr)
    sys.exit(1)


def load(path):
    try:
        with safe_open(path, framework="pt") as f:
            return {k: f.get_tensor(k) for k in f.keys()}, f.metadata()
    except (OSError, ValueError) as e:
        fail(f"cannot read {path}: {e}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", help="first model (weight 1 - t)")
    ap.add_argument("b", help="second model (weight t)")
    ap.add_argument("--t", type=float, required=True, help="weight of the second model, in [0, 1]")
    ap.add_argument("-o", "--out", required=True, help="output safetensors file")
    args = ap.parse_args()
    if not 0.0 <= args.t <= 1.0:
        fail(f"--t must be in [0, 1], got {args.t}")
    a, meta = load(args.a)
    b, _ = load(args.b)
    if a.keys() != b.keys():
        only = sorted(a.keys() ^ b.keys())
        fail(f"{args.a} and {args.b} hold different tensors (e.g. {only[0]!r})")
    out = {}
    for name, ta in a.items():
        tb = b[name]
        if ta.shape != tb.shape or ta.dtype != tb.dtype:
            fail(f"tensor {name!r}: {tuple(ta.shape)} {ta.dtype} in {args.a} but {tuple(tb.shape)} {tb.dtype} in {args.b}")
        if not ta.is_floating_point():
            if not bool((ta == tb).all()):
                fail(f"tensor {name!r} is not floating point and differs between the two models")
            out[name] = ta
            continue
        out[name] = ((1.0 - args.t) * ta.double() + args.t * tb.double()).to(ta.dtype).contiguous()
    tmp = args.out + ".partial"  # as export_model and export_vit
    save_file(out, tmp, metadata=meta)
    os.replace(tmp, args.out)
    print(f"{args.out}: {len(out)} tensors, {1 - args.t:g} x {args.a} + {args.t:g} x {args.b}")


if __name__ == "__main__":
    main()
