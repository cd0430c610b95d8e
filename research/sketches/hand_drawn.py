#!/usr/bin/env python3
"""Writes the hand-authored example sketches of examples/sketches/ (*_hand.png).

These are not rendered from any mesh: each stroke below was placed by hand as 2D pixel
coordinates on the 224 px canvas, looking at the side-left view (azimuth 45, elevation 20)
of `las-vk sketch` drawings, and is drawn with a little pen wobble (seeded) as a 3 px black
line on white, the look of the official training sketches. They test how the sketch model
copes with drawings that no renderer made: imprecise perspective, uneven lines.

    python3 research/sketches/hand_drawn.py [--out examples/sketches]
"""

import argparse
import math
import os
import random

from PIL import Image, ImageDraw

# Strokes per sketch: polylines of (x, y) pixels.
SKETCHES = {
    "chair_hand": [
        [(70, 44), (108, 38), (111, 110), (73, 120), (70, 44)],  # back frame
        [(78, 56), (101, 52), (103, 100), (80, 106), (78, 56)],  # back opening
        [(73, 120), (111, 110), (154, 118), (116, 132), (73, 120)],  # seat top
        [(116, 132), (116, 139), (154, 125), (154, 118)],  # seat front edge
        [(73, 120), (73, 127), (116, 139)],  # seat left edge
        [(76, 127), (76, 170)],  # back-left leg
        [(112, 138), (112, 182)], [(119, 137), (119, 182)],  # front-left leg
        [(146, 128), (146, 170)], [(152, 126), (152, 168)],  # front-right leg
        [(106, 114), (106, 150)],  # back-right leg
    ],
    "table_hand": [
        [(48, 78), (128, 64), (178, 80), (98, 98), (48, 78)],  # top
        [(48, 78), (48, 86), (98, 106), (178, 88), (178, 80)],  # top thickness
        [(54, 88), (54, 160)], [(62, 91), (62, 158)],  # left leg
        [(94, 104), (94, 182)], [(102, 104), (102, 182)],  # front leg
        [(166, 92), (166, 164)], [(174, 89), (174, 162)],  # right leg
        [(62, 126), (94, 138)], [(62, 132), (94, 144)],  # lower bar, left side
        [(102, 142), (166, 126)], [(102, 148), (166, 132)],  # lower bar, front
        [(62, 104), (94, 116)], [(62, 110), (94, 122)],  # upper bar, left side
        [(102, 120), (166, 104)], [(102, 126), (166, 110)],  # upper bar, front
    ],
    "car_hand": [
        [(40, 112), (60, 96), (96, 92), (118, 72), (150, 70), (172, 86), (190, 96), (192, 122),
         (150, 140), (84, 142), (42, 128), (40, 112)],  # body outline
        [(98, 92), (152, 90), (172, 86)],  # shoulder line
        [(122, 76), (148, 74), (156, 88), (118, 90), (122, 76)],  # window
        [(84, 142), (86, 124), (104, 120), (110, 138)],  # front wheel arch
        [(150, 140), (152, 122), (168, 118), (176, 132)],  # rear wheel arch
        [(86 + 11 * math.cos(a / 8 * math.pi), 138 + 11 * math.sin(a / 8 * math.pi)) for a in range(17)],
        [(163 + 10 * math.cos(a / 8 * math.pi), 132 + 10 * math.sin(a / 8 * math.pi)) for a in range(17)],
    ],
}


def wobble(points, rng, amount=1.2, step=6.0):
    """The polyline resampled every `step` px with a smooth random offset."""
    out = []
    phase, freq = rng.uniform(0, 2 * math.pi), rng.uniform(0.05, 0.12)
    t = 0.0
    for (x0, y0), (x1, y1) in zip(points, points[1:]):
        n = max(1, int(math.hypot(x1 - x0, y1 - y0) / step))
        for i in range(n):
            u = i / n
            t += 1
            off = amount * math.sin(phase + freq * t * step)
            out.append((x0 + (x1 - x0) * u + off, y0 + (y1 - y0) * u - off))
    out.append(points[-1])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "..", "examples", "sketches"))
    args = ap.parse_args()
    for name, strokes in SKETCHES.items():
        rng = random.Random(name)
        img = Image.new("L", (224, 224), 255)
        d = ImageDraw.Draw(img)
        for s in strokes:
            d.line(wobble(s, rng), fill=0, width=3, joint="curve")
        path = os.path.join(args.out, f"{name}.png")
        tmp = path + ".partial.png"
        img.save(tmp)
        os.replace(tmp, path)
        print(path)


if __name__ == "__main__":
    main()
