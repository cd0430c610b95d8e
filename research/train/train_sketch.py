#!/usr/bin/env python3
"""Trains a sketch-conditioned occupancy model jointly with a small ViT, on procedural shapes
and their synthetic sketches (the default sketch model's recipe; no pretrained ViT can be
shipped, so the image encoder is learned here instead of the official frozen ViT-H).

    pip install torch numpy safetensors timm
    las-vk dataset procedural --out data/procedural --meshes
    research/train/sketch_model.sh sketches        # las-vk sketch --dataset for every shape
    python3 research/train/train_sketch.py --data data/procedural --out target/sketch/occupancy.safetensors \\
        [--res 32] [--base 8] [--vit-width 64] [--vit-depth 2] [--vit-heads 2] [--steps 2000] [--batch 16]
        [--init OCC.safetensors --init-vit VIT.safetensors] [--oversample table:3] [--oversample table/bar:8]
        [--gap-weight W]

`--init` / `--init-vit` start from an exported model and its ViT (for instance the bundled
one, to fine-tune it on new data) instead of random weights; the architecture flags must
match it. `--oversample CATEGORY:K` draws that category's shapes K times as often;
`--oversample CATEGORY/TEXT:K` only those whose variant (`<data>/<category>_variants.tsv`)
contains TEXT, e.g. `table/bar:8` for the tables with stacked bars. Later specs override
earlier ones for the shapes they match. `--gap-weight W` weighs the loss 1 + W times at the
targets' narrow gaps (empty cells that a 3^3 closing fills, such as the one-cell rows between
the bar levels of a low table at 32^3), normalised by the weights' sum.

Occupancy targets, schedule, self-conditioning, loss, optimiser and EMA as train_occupancy.py
(docs/spec-notes.md section 9). The condition: one of the shape's 50 sketches
(`<data>/sketches/<category>/<stem>/<view>_<j>.png`, preprocessed as las-vk does: white RGB,
224 px, CLIP normalisation) through a timm ViT (patch 14, so its 16 x 16 patch grid is the
official one; CLIP-style norm_pre, no patch bias, LayerNorm eps 1e-5), class token dropped;
cross-attention at 8^3 and 4^3 with the view mask of the sketch's nominal view (as the
official training pairs a jittered sketch with its nominal view's camera), kernel size 4;
with probability 0.1 the sketch is replaced by a white image (classifier-free guidance's
"none"). Exports the EMA weights as a las-vk occupancy model (`--out`) and the ViT as a las-vk
ViT file (`<out stem>.vit.safetensors`).
"""

import functools
import os
import sys

import numpy as np
import timm
import torch
import torch.nn.functional as F
from PIL import Image
from safetensors.torch import load_file, save_file

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "tools", "fixtures"))
from make_dense_fixtures import projection, view_mask  # noqa: E402
from make_sketch_unet_fixtures import SketchUNet  # noqa: E402

sys.path.insert(0, HERE)
from common import Trainer, arguments, diffuse, export_model  # noqa: E402
from train_occupancy import CATEGORIES, load_occupancies  # noqa: E402

MEAN = torch.tensor([0.48145466, 0.4578275, 0.40821073])[:, None, None]
STD = torch.tensor([0.26862954, 0.26130258, 0.27577711])[:, None, None]


def sketch_paths(data):
    """Per training shape (the order of load_occupancies): its 50 sketch files."""
    out = []
    for c in CATEGORIES:
        lst = os.path.join(data, f"{c}_train.lst")
        if not os.path.exists(lst):
            continue
        for stem in open(lst).read().split():
            d = os.path.join(data, "sketches", c, stem)
            files = [os.path.join(d, f"{v}_{j}.png") for v in range(5) for j in range(10)]
            missing = [f for f in files if not os.path.exists(f)]
            if missing:
                raise SystemExit(f"error: {missing[0]} is missing (run research/train/sketch_model.sh sketches)")
            out.append(files)
    return out


def variant_matches(data, category, text, cats):
    """Per training shape (the order of load_occupancies): whether it is a `category` shape whose
    variant contains `text` (every shape of the category when `text` is empty)."""
    matches = cats == CATEGORIES.index(category)
    if not text or not matches.any():
        return matches
    tsv = os.path.join(data, f"{category}_variants.tsv")
    if not os.path.exists(tsv):
        raise SystemExit(f"error: {tsv} is missing (--oversample {category}/{text} needs the dataset's variant list)")
    variants = dict(line.split("\t", 1) for line in open(tsv).read().splitlines()[1:] if "\t" in line)
    stems = open(os.path.join(data, f"{category}_train.lst")).read().split()
    first = int(matches.nonzero()[0])  # load_occupancies keeps each category's shapes together
    for i, stem in enumerate(stems):
        matches[first + i] = text in variants.get(stem, "")
    return matches


def gap_cells(x0):
    """Per voxel of the {-1, 1} targets (N, 1, R, R, R): whether it is an empty cell that a 3^3
    closing fills, a gap of one or two cells between structures (e.g. between stacked bar
    levels of a low table, which a model that draws one solid block gets wrong)."""
    occ = (x0 > 0).float()
    closed = -F.max_pool3d(-F.max_pool3d(occ, 3, 1, 1), 3, 1, 1)
    return closed != occ


def load_image(path):
    """A 224 px gray sketch as the normalised ViT input (3, 224, 224)."""
    g = torch.from_numpy(np.asarray(Image.open(path).convert("RGB"), dtype=np.uint8).copy()).permute(2, 0, 1)
    return (g.float() / 255 - MEAN) / STD


class SketchModel(torch.nn.Module):
    """The ViT and the sketch U-Net, trained together."""

    def __init__(self, args):
        super().__init__()
        self.vit = timm.models.vision_transformer.VisionTransformer(
            img_size=224, patch_size=14, embed_dim=args.vit_width, depth=args.vit_depth, num_heads=args.vit_heads,
            mlp_ratio=4.0, qkv_bias=True, pre_norm=True, num_classes=0, global_pool="token", class_token=True,
            norm_layer=functools.partial(torch.nn.LayerNorm, eps=1e-5))
        self.unet = SketchUNet(args.res, args.base, args.attention, args.heads, args.vit_width)

    def forward(self, xt, sc, ls, images, masks):
        feats = self.vit.forward_features(images)[:, 1:]
        return self.unet(xt, sc, ls, feats, masks)


def export_vit(vit, path, heads):
    """The ViT as a las-vk ViT file (timm names, heads / eps in the metadata)."""
    meta = {"format": "las-vk vit", "heads": str(heads), "eps": "1e-05", "source": "research/train/train_sketch.py"}
    tensors = {k: v.detach().float().contiguous() for k, v in vit.state_dict().items() if not k.startswith("head")}
    tmp = path + ".partial"
    save_file(tensors, tmp, metadata=meta)
    os.replace(tmp, path)


def main():
    ap = arguments(__doc__, base=8, batch=16)
    ap.add_argument("--res", type=int, default=32)
    ap.add_argument("--attention", type=int, nargs="*", default=[])
    ap.add_argument("--heads", type=int, default=4)
    ap.add_argument("--vit-width", type=int, default=64)
    ap.add_argument("--vit-depth", type=int, default=2)
    ap.add_argument("--vit-heads", type=int, default=2)
    ap.add_argument("--kernel-size", type=float, default=4.0)
    ap.add_argument("--init", help="las-vk sketch occupancy model to start from")
    ap.add_argument("--init-vit", help="its ViT file (needed with --init)")
    ap.add_argument("--oversample", action="append", default=[], metavar="CATEGORY:K")
    ap.add_argument("--gap-weight", type=float, default=0.0, metavar="W",
                    help="weigh the loss 1 + W times at the targets' one- or two-cell gaps (default 0: plain MSE)")
    args = ap.parse_args()
    if bool(args.init) != bool(args.init_vit):
        raise SystemExit("error: --init and --init-vit go together (the U-Net and the ViT it was trained with)")
    for path in filter(None, (args.init, args.init_vit)):
        if not os.path.isfile(path):
            raise SystemExit(f"error: {path} (--init / --init-vit) does not exist")
    # Checked before the data loads (a minute), so a typo fails at once.
    oversample = []
    for spec in args.oversample:
        key, _, k = spec.rpartition(":")
        name, _, text = key.partition("/")
        if name not in CATEGORIES or not k.replace(".", "", 1).isdigit():
            raise SystemExit(f"error: --oversample {spec}: expected CATEGORY[/VARIANT TEXT]:K with CATEGORY one of "
                             f"{', '.join(CATEGORIES)}")
        oversample.append((name, text, float(k)))
    if args.gap_weight < 0:
        raise SystemExit(f"error: --gap-weight {args.gap_weight:g}: must be 0 or more")
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    x0_all, cats = load_occupancies(args.data, args.res)
    weights = torch.ones(len(x0_all))
    for name, text, k in oversample:
        chosen = variant_matches(args.data, name, text, cats)
        if not chosen.any():
            raise SystemExit(f"error: --oversample {name}/{text}:{k:g}: no training {name} has a variant containing "
                             f"{text!r} (see {os.path.join(args.data, name + '_variants.tsv')})")
        weights[chosen] = k
        print(f"--oversample {name}{'/' + text if text else ''}: {int(chosen.sum())} training shapes drawn {k:g}x as often",
              flush=True)
    gaps = None
    if args.gap_weight:
        gaps = torch.cat([gap_cells(x0_all[i:i + 64]) for i in range(0, len(x0_all), 64)])
        print(f"--gap-weight {args.gap_weight:g}: {gaps.float().mean() * 100:.3f} % of the voxels are gaps, in "
              f"{int(gaps.flatten(1).any(1).sum())} of {len(gaps)} shapes", flush=True)
    sketches = sketch_paths(args.data)
    assert len(sketches) == len(x0_all), (len(sketches), len(x0_all))
    # The nominal views' masks at 8^3 and 4^3 (the pairing of the official training).
    nominal = [projection(45 * v, 20) for v in range(5)]
    masks_of = [{g: view_mask(p, g, args.kernel_size) for g in (8, 4)} for p in nominal]
    white = ((torch.ones(3, 224, 224) - MEAN) / STD)
    net = SketchModel(args)
    if args.init:
        for module, path in ((net.unet, args.init), (net.vit, args.init_vit)):
            try:
                module.load_state_dict(load_file(path))
            except RuntimeError as e:  # missing, unexpected or other-shaped tensors: other flags
                detail = next((line.strip() for line in str(e).splitlines()[1:] if line.strip()), str(e))
                raise SystemExit(f"error: {path} does not match the architecture flags: {detail}")
    config = {"image_size": args.res, "base_channels": args.base,
              "attention_resolutions": ",".join(map(str, args.attention)), "with_attention": str(bool(args.attention)).lower(),
              "num_heads": args.heads, "use_text_condition": "false", "use_sketch_condition": "true",
              "noise_schedule": "linear", "kernel_size": args.kernel_size}
    vit_path = os.path.splitext(args.out)[0] + ".vit.safetensors"

    def export(ema, path):
        export_model(ema.unet.state_dict(), "occupancy", config, "research/train/train_sketch.py", path)
        export_vit(ema.vit, vit_path, args.vit_heads)

    tr = Trainer(net, SketchModel(args), args, export)
    print(f"{len(x0_all)} shapes x 50 sketches, {sum(p.numel() for p in net.parameters()) / 1e6:.2f} M parameters "
          f"(ViT {sum(p.numel() for p in net.vit.parameters()) / 1e6:.2f} M)", flush=True)
    while tr.running():
        # randint without --oversample: the first bundled model's recorded run drew its batches so.
        idx = (torch.multinomial(weights, args.batch, replacement=True) if oversample
               else torch.randint(0, len(x0_all), (args.batch,)))
        pick = torch.randint(0, 50, (args.batch,))
        x0 = x0_all[idx]
        images = torch.stack([white if torch.rand(()) < 0.1 else load_image(sketches[i][k]) for i, k in zip(idx.tolist(), pick.tolist())])
        views = (pick // 10).tolist()
        masks = {g: torch.stack([masks_of[v][g] for v in views]) for g in (8, 4)}
        ls, xt = diffuse(x0)
        sc = torch.zeros_like(x0)
        if torch.rand(()) < 0.5:
            with torch.no_grad():
                sc = net(xt, sc, ls, images, masks)
        err = (net(xt, sc, ls, images, masks) - x0).square()
        if gaps is not None:
            # Normalised by the weights' sum, so the loss stays on the scale of the plain MSE.
            w = 1 + args.gap_weight * gaps[idx].float()
            loss = (w * err).sum() / w.sum()
        else:
            loss = err.mean()
        tr.step(loss, clip=1.0)
    tr.done()
    print(f"ViT: {vit_path}")


if __name__ == "__main__":
    main()
