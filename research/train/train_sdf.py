#!/usr/bin/env python3
"""Trains the SDF stage of the bundled model (Rb = 32 -> 64^3 leaves) on `las-vk dataset
procedural` output.

    pip install torch numpy safetensors ocnn==2.3.3
    python3 research/train/train_sdf.py --data data/procedural --out models/sdf.safetensors \\
        [--base 16] [--steps 20000] [--batch 4] [--threads 2] [--resume ckpt.pt]

The official recipe (docs/spec-notes.md sections 9 and 3.1) on this
repository's ocnn U-Net (tools/fixtures/ocnn_unet.py, official parameter names):
- the 128^3 SDF is averaged to 64^3 (the value at the 64^3 cell centres for a linear field);
- a 64^3 voxel is surface if |sdf| < 1/32 * (1 + U(-0.3, 0.3)) (jittered per voxel), the 32^3
  occupied cells are their 2x2x2 maxima, the leaves are the 8 children of every occupied cell;
- leaf features clip(sdf - offset, +-0.05) / 0.05 (offset 0 officially; see --surface-offset);
  t ~ U(0, 1) per sample, x_t = alpha x0 + sigma eps;
  loss: per-sample mean squared error of f(x_t, log_snr) against x0, averaged over the batch;
- AdamW 1e-4, EMA 0.999. Resumable; exports the EMA weights as a las-vk model file.
"""

import os
import sys

import numpy as np
import ocnn
import torch
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "tools", "fixtures"))
from ocnn_unet import SdfUNet  # noqa: E402

sys.path.insert(0, HERE)
from common import Trainer, arguments, export_model, log_snr  # noqa: E402

CATEGORIES = ["chair", "table", "car", "airplane", "rifle"]
CLIP = 0.05
R0 = 32


def load_sdfs(data):
    grids = []
    for c in CATEGORIES:
        lst = os.path.join(data, f"{c}_train.lst")
        if os.path.exists(lst):
            for stem in open(lst).read().split():
                g = torch.from_numpy(np.load(os.path.join(data, c, stem + ".npy")))[None, None]
                grids.append(F.avg_pool3d(g, g.shape[-1] // (2 * R0))[0, 0])
    if not grids:
        raise SystemExit(f"error: no training shapes under {data} (run `las-vk dataset procedural --out {data}`)")
    return grids


def sample_octree(sdf64s, gen, offset):
    """The batch octree with clipped SDF leaf features (ocnn row order) and per-row batch ids."""
    octrees = []
    for sdf in sdf64s:
        thr = (1 / 32) * (1 + (torch.rand(sdf.shape, generator=gen) * 0.6 - 0.3))
        occ = F.max_pool3d((sdf.abs() < thr).float()[None, None], 2)[0, 0]
        cells = occ.nonzero()
        t = torch.tensor([(a, b, c) for a in (0, 1) for b in (0, 1) for c in (0, 1)])
        leaves = (2 * cells[:, None, :] + t[None]).reshape(-1, 3)
        feat = ((sdf[leaves[:, 0], leaves[:, 1], leaves[:, 2]] - offset).clamp(-CLIP, CLIP) / CLIP)[:, None]
        pts = (2 * leaves.double() + 1) / (2 * R0) - 1
        points = ocnn.octree.Points(pts.float(), features=feat.float())
        points.clip(min=-1, max=1)
        octree = ocnn.octree.Octree(depth=6, full_depth=1)
        octree.build_octree(points)
        octrees.append(octree)
    octree = ocnn.octree.merge_octrees(octrees)
    octree.construct_all_neigh()
    return octree


def main():
    ap = arguments(__doc__, base=16, batch=4)
    ap.add_argument("--surface-offset", type=float, default=0.0,
                    help="learn the SDF minus this (an outward offset surface); at Rb = 32 (64^3 leaves) parts "
                         "thinner than one cell vanish from the target, 1/64 (half a cell) keeps them")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    gen = torch.Generator().manual_seed(args.seed)
    sdfs = load_sdfs(args.data)
    net = SdfUNet(args.base, 6)
    config = {"base_channels": args.base, "base_size": R0, "upfactor": 2, "sdf_clip_value": CLIP, "noise_schedule": "linear"}
    extra = {"training.surface_offset": repr(args.surface_offset)}
    export = lambda ema, path: export_model(ema.state_dict_official(), "sdf", config, "research/train/train_sdf.py", path, extra)
    tr = Trainer(net, SdfUNet(args.base, 6), args, export)
    print(f"{len(sdfs)} shapes, {sum(p.numel() for p in net.parameters()) / 1e6:.2f} M parameters", flush=True)
    while tr.running():
        idx = torch.randint(0, len(sdfs), (args.batch,), generator=gen)
        octree = sample_octree([sdfs[i] for i in idx], gen, args.surface_offset)
        x0 = octree.features[6]
        bid = octree.batch_id(6, True)
        ls = log_snr(torch.rand(args.batch, generator=gen))
        alpha, sigma = torch.sigmoid(ls).sqrt()[bid][:, None], torch.sigmoid(-ls).sqrt()[bid][:, None]
        xt = alpha * x0 + sigma * torch.randn(x0.shape, generator=gen)
        err = (net(xt, ls, octree) - x0).pow(2)[:, 0]
        per_sample = torch.zeros(args.batch).index_add_(0, bid, err) / torch.bincount(bid, minlength=args.batch).clamp(min=1)
        tr.step(per_sample.mean())
    tr.done()


if __name__ == "__main__":
    main()
