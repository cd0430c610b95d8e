#!/usr/bin/env python3
"""Contact sheet of sketch-conditioned samples: one block per input sketch, the input on the
left, then per sample its re-drawn sketch from the input's view (top) and its shaded preview
(bottom). Used for docs/sketch_*.png (research/train/sketch_model.sh demo).

    python3 research/train/sketch_sheet.py -o docs/sketch_bars.png \\
        --row "1 bar level" examples/sketches/table_bars_1.png target/sketch/demo/table_bars_1 ...

Each row's folder holds the samples' `<name>.png` previews and `<name>_sketch.png` re-drawn
sketches (sorted by name).
"""

import argparse
import glob
import os

from PIL import Image, ImageDraw

TILE = 224
PAD = 6


def tile(path):
    img = Image.open(path).convert("RGB")
    img.thumbnail((TILE, TILE), Image.LANCZOS)
    out = Image.new("RGB", (TILE, TILE), "white")
    out.paste(img, ((TILE - img.width) // 2, (TILE - img.height) // 2))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--row", nargs=3, action="append", metavar=("LABEL", "SKETCH", "DIR"), required=True)
    ap.add_argument("--max", type=int, default=5, help="samples per row")
    args = ap.parse_args()
    rows = []
    for label, sketch, folder in args.row:
        drawn = sorted(glob.glob(os.path.join(folder, "*_sketch.png")))[: args.max]
        if not drawn:
            raise SystemExit(f"{folder}: no *_sketch.png samples")
        previews = [p.replace("_sketch.png", ".png") for p in drawn]
        rows.append((label, tile(sketch), [tile(p) for p in drawn], [tile(p) for p in previews]))
    cols = 1 + max(len(r[2]) for r in rows)
    label_h = 22
    w = cols * (TILE + PAD) + PAD
    h = len(rows) * (2 * TILE + label_h + 2 * PAD) + PAD
    sheet = Image.new("RGB", (w, h), (235, 235, 235))
    draw = ImageDraw.Draw(sheet)
    y = PAD
    for label, sketch, drawn, previews in rows:
        draw.text((PAD, y + 4), f"{label}: input, then each sample re-drawn from the same view and shaded", fill="black")
        y += label_h
        sheet.paste(sketch, (PAD, y + TILE // 2))
        for i, (d, p) in enumerate(zip(drawn, previews)):
            x = PAD + (i + 1) * (TILE + PAD)
            sheet.paste(d, (x, y))
            sheet.paste(p, (x, y + TILE + PAD))
        y += 2 * TILE + 2 * PAD
    tmp = args.out + ".tmp.png"
    sheet.save(tmp)
    os.replace(tmp, args.out)
    print(f"{args.out}: {len(rows)} rows")


if __name__ == "__main__":
    main()
