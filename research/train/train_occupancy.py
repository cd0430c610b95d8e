#!/usr/bin/env python3
"""Trains the occupancy stage of the bundled model on `las-vk dataset procedural` output.

    pip install torch numpy safetensors
    las-vk dataset procedural --out data/procedural
    python3 research/train/train_occupancy.py --data data/procedural --out models/occupancy.safetensors \\
        [--res 32] [--base 16] [--steps 20000] [--batch 16] [--threads 2] [--resume ckpt.pt]

The official recipe (docs/spec-notes.md section 9) on this repository's PyTorch U-Net
(tools/fixtures/make_occupancy_fixtures.py, official parameter names): occupancy target
2 * occ - 1 at resolution R, where a 128^3 cell is surface if |sdf| < 1/32 and the R^3 cell
is the max over its sub-cells; t ~ U(0, 1), x_t = alpha x0 + sigma eps, loss MSE(f(x_t,
log_snr, c, sc), x0); self-conditioning with probability 0.5; the text condition is the
shipped CLIP feature of the shape's category, replaced by "an object" with probability 0.1;
AdamW 1e-4, gradient clip 1.0, EMA 0.999. Resumable (--resume, checkpoint every
--save-every steps); logs the loss; exports the EMA weights as a las-vk model file.
"""

import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "tools", "fixtures"))
from make_occupancy_fixtures import OccupancyUNet  # noqa: E402

sys.path.insert(0, HERE)
from common import Trainer, arguments, diffuse, export_model  # noqa: E402

CATEGORIES = ["chair", "table", "car", "airplane", "rifle"]
COND_DIR = os.path.join(HERE, "..", "..", "graph", "data", "conditioning")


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


def main():
    ap = arguments(__doc__, base=16, batch=16)
    ap.add_argument("--res", type=int, default=32)
    ap.add_argument("--attention", type=int, nargs="*", default=[8])
    ap.add_argument("--heads", type=int, default=4)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    x0_all, cats = load_occupancies(args.data, args.res)
    feats = torch.stack([torch.from_numpy(np.load(os.path.join(COND_DIR, f"{c}.npy")).astype(np.float32)) for c in CATEGORIES])
    uncond = torch.from_numpy(np.load(os.path.join(COND_DIR, "an_object.npy")).astype(np.float32))
    net = OccupancyUNet(args.res, args.base, args.attention, args.heads, True)
    config = {"image_size": args.res, "base_channels": args.base, "attention_resolutions": ",".join(map(str, args.attention)),
              "with_attention": "true", "num_heads": args.heads, "use_text_condition": "true", "noise_schedule": "linear"}
    export = lambda ema, path: export_model(ema.state_dict(), "occupancy", config, "research/train/train_occupancy.py", path)
    tr = Trainer(net, OccupancyUNet(args.res, args.base, args.attention, args.heads, True), args, export)
    print(f"{len(x0_all)} shapes at {args.res}^3, {sum(p.numel() for p in net.parameters()) / 1e6:.2f} M parameters", flush=True)
    while tr.running():
        idx = torch.randint(0, len(x0_all), (args.batch,))
        x0 = x0_all[idx]
        cond = feats[cats[idx]].clone()
        cond[torch.rand(args.batch) < 0.1] = uncond
        ls, xt = diffuse(x0)
        sc = torch.zeros_like(x0)
        if torch.rand(()) < 0.5:
            with torch.no_grad():
                sc = net(xt, sc, ls, cond)
        tr.step(F.mse_loss(net(xt, sc, ls, cond), x0), clip=1.0)
    tr.done()


if __name__ == "__main__":
    main()
