#!/usr/bin/env python3
"""Counts the horizontal bar levels of table meshes (the local-control demo's measure).

    python3 research/train/count_bar_levels.py MESH.glb|MESH.obj ...     # path, levels, kinds, layer count
    python3 research/train/count_bar_levels.py --check DATA               # the counter on the truth

Meshes in the grid frame ([-1, 1]^3, y up: the training data's frame, `las-vk sample
--grid-frame`). The surface is sampled (area-weighted points) into a 64^3 grid of surface
cells. The top is the widest layer in the upper half down to the lowest layer at least half as
wide within TOP_DEPTH layers under it; leg columns are the (x, z) cells occupied in most layers
between the floor and the top, grown by one cell.

The count is taken per side of the legs' rectangle: a side's band is its two legs' columns
across, the cells strictly between the legs along. A layer of the band holds a level when at
least MIN_FACE_CELLS cells along it have surface outside the leg columns; runs of such layers
(gaps of one layer bridged) are candidate levels, and a level counts only when, over its
layers, it covers at least SPAN of the length between the legs (a stub off one leg does not
count). The table's count is that of its side with the most levels: what a sketch's
horizontal strokes between two legs show. Each level is also called a slab when it covers
more than SLAB_COVER of the inside of the legs' rectangle (3 cells in from it), else a bar.

The older whole-layer count (printed last) takes a layer as holding a level when at least
MIN_CELLS of all its surface cells lie outside the leg columns, whatever side they are on: it
merges bars at different heights on different sides into one level, and it counts stubs.

Output per mesh: path, levels by sides ("-" when no four legs stand on a rectangle's
corners), their kinds, levels by whole layers.

`--check DATA` runs the counter on the held-out four-legged tables of a `las-vk dataset
procedural --meshes` folder, whose variants (`table_variants.tsv`) name their bar levels, and
prints how often it agrees: the counter is only worth its numbers where it reads the truth.
"""

import argparse
import json
import os
import struct
import sys

import numpy as np

RES = 64
MIN_CELLS = 6
TOP_DEPTH = 6
SLAB_COVER = 0.5
MIN_FACE_CELLS = 3
SPAN = 0.5
POINTS = 400_000


def load_obj(path):
    verts, faces = [], []
    for line in open(path):
        if line.startswith("v "):
            verts.append([float(t) for t in line.split()[1:4]])
        elif line.startswith("f "):
            idx = [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
            faces.extend([idx[0], idx[i], idx[i + 1]] for i in range(1, len(idx) - 1))
    return np.asarray(verts, dtype=np.float64), np.asarray(faces, dtype=np.int64)


def load_glb(path):
    """Positions and triangle indices of every triangle primitive of a binary glTF."""
    data = open(path, "rb").read()
    magic, _, length = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF":
        raise SystemExit(f"error: {path} is not a binary glTF file")
    chunks, off = {}, 12
    while off < length:
        size, kind = struct.unpack_from("<I4s", data, off)
        chunks[kind] = data[off + 8:off + 8 + size]
        off += 8 + size
    gltf, binary = json.loads(chunks[b"JSON"]), chunks.get(b"BIN\x00", b"")

    def accessor(i, dtype, width):
        a = gltf["accessors"][i]
        view = gltf["bufferViews"][a["bufferView"]]
        start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
        n = a["count"] * width
        return np.frombuffer(binary, dtype=dtype, count=n, offset=start).reshape(a["count"], width)

    kinds = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32}
    verts, faces = [], []
    for mesh in gltf.get("meshes", []):
        for prim in mesh["primitives"]:
            if prim.get("mode", 4) != 4:
                continue
            v = accessor(prim["attributes"]["POSITION"], np.float32, 3).astype(np.float64)
            ind = gltf["accessors"][prim["indices"]]
            f = accessor(prim["indices"], kinds[ind["componentType"]], 1).reshape(-1, 3).astype(np.int64)
            faces.append(f + sum(len(x) for x in verts))
            verts.append(v)
    if not verts:
        raise SystemExit(f"error: {path} has no triangles")
    return np.concatenate(verts), np.concatenate(faces)


def surface_cells(verts, faces, rng):
    """(RES, RES, RES) bool: cells holding sampled surface points (index order x, y, z)."""
    a, b, c = (verts[faces[:, i]] for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    tri = rng.choice(len(faces), POINTS, p=area / area.sum())
    u, v = rng.random(POINTS), rng.random(POINTS)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    p = a[tri] + u[:, None] * (b[tri] - a[tri]) + v[:, None] * (c[tri] - a[tri])
    ijk = np.clip(((p + 1) / 2 * RES).astype(int), 0, RES - 1)
    grid = np.zeros((RES, RES, RES), dtype=bool)
    grid[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
    return grid


def split_sides(cells):
    """The leg cells' coordinates along one axis split at their widest gap: (low side's first,
    low side's last, high side's first, high side's last), or None without two sides."""
    u = np.unique(cells)
    if len(u) < 2 or np.diff(u).max() < 4:
        return None
    cut = int(np.argmax(np.diff(u)))
    return u[0], u[cut], u[cut + 1], u[-1]


def structure(grid):
    """(between, legs, grown): the layers from the floor to the underside of the top, the leg
    columns ((x, z) cells occupied in most of those layers) and the leg columns grown by one
    cell; None for an empty grid or one with no layers under its top."""
    area = grid.sum(axis=(0, 2))  # per y layer
    layers = np.nonzero(area)[0]
    if len(layers) == 0:
        return None
    floor, ceiling = layers[0], layers[-1]
    mid = (floor + ceiling) // 2
    top = mid + int(np.argmax(area[mid:ceiling + 1]))
    # A box top has two wide layers (its faces) a few cells apart: the lower one within
    # TOP_DEPTH layers is the underside.
    top_low = min(l for l in range(max(floor + 1, top - TOP_DEPTH), top + 1) if area[l] >= 0.5 * area[top])
    between = grid[:, floor:top_low, :]
    if between.shape[1] == 0:
        return None
    legs = between.mean(axis=1) >= 0.7
    grown = legs.copy()
    for dx in (-1, 0, 1):
        for dz in (-1, 0, 1):
            grown |= np.roll(np.roll(legs, dx, axis=0), dz, axis=1)
    return between, legs, grown


def runs_of(level):
    """Runs of True layers, the feet and the top's underside (two layers each) left out; a new
    run starts after two or more empty layers (one is bridged)."""
    level = level.copy()
    level[:2] = False  # feet and blobs where the legs meet the floor
    level[-2:] = False  # the underside of the top
    on = np.nonzero(level)[0]
    return np.split(on, np.nonzero(np.diff(on) > 2)[0] + 1) if len(on) else []


def kind_of(between, legs, run):
    """Bar or slab: how much of the inside of the legs' rectangle (3 cells in from it) the
    level covers."""
    xs, zs = np.nonzero(legs)
    inner = np.zeros_like(legs)
    if len(xs):
        inner[xs.min() + 3:xs.max() - 2, zs.min() + 3:zs.max() - 2] = True
    cover = between[:, run[0]:run[-1] + 1, :].any(axis=1) & inner
    return "slab" if inner.any() and cover.sum() > SLAB_COVER * inner.sum() else "bar"


def count_levels(found):
    """The levels of the whole table (`structure`'s output), bottom up, each "bar" or "slab"
    (module docstring)."""
    if found is None:
        return []
    between, legs, grown = found
    outside = (between & ~grown[:, None, :]).sum(axis=(0, 2))
    return [kind_of(between, legs, run) for run in runs_of(outside >= MIN_CELLS)]


def face_levels(found):
    """Per side of the legs' rectangle (`structure`'s output; x low, x high, z low, z high):
    its levels, bottom up, each "bar" or "slab", counting only those that span at least SPAN
    of the side between its two legs; None when the leg columns do not stand on a rectangle's
    four corners."""
    if found is None:
        return None
    between, legs, grown = found
    xs, zs = np.nonzero(legs)
    sx, sz = split_sides(xs), split_sides(zs)
    if sx is None or sz is None:
        return None
    faces = []
    # The z sides are the x sides of the grid with x and z swapped.
    for cells, cols, sides, across in ((between, grown, sx, sz), (between.transpose(2, 1, 0), grown.T, sz, sx)):
        # Along the side: the cells strictly between its two legs' grown columns.
        along = np.arange(across[1] + 2, across[2] - 1)
        for first, last in ((sides[0], sides[1]), (sides[2], sides[3])):
            band = slice(max(first - 1, 0), last + 2)
            covered = (cells[band] & ~cols[band, None, :])[:, :, along].any(axis=0)
            levels = []
            for run in runs_of(covered.sum(axis=1) >= MIN_FACE_CELLS):
                if covered[run].any(axis=0).sum() >= SPAN * len(along):
                    levels.append(kind_of(between, legs, run))
            faces.append(levels)
    return faces


def count_file(path, seed=0):
    """(levels by sides, levels by whole layers): the side with the most levels that span half
    of it (None when no four legs stand on a rectangle), and the whole-layer count."""
    loader = load_glb if path.endswith(".glb") else load_obj
    verts, faces = loader(path)
    found = structure(surface_cells(verts, faces, np.random.default_rng(seed)))
    sides = face_levels(found)
    return (max(sides, key=len) if sides is not None else None), count_levels(found)


def check(data):
    variants = dict(line.split("\t", 1) for line in open(os.path.join(data, "table_variants.tsv")).read().splitlines()[1:])
    stems = open(os.path.join(data, "table_heldout.lst")).read().split()
    right, right_layers, total = {}, {}, {}
    for stem in stems:
        v = variants.get(stem, "")
        if not v.startswith("four-legs"):
            continue
        truth = int(v.split(", ")[1][0]) if ", " in v else 0
        sides, layers = count_file(os.path.join(data, "table", stem + ".obj"))
        got = len(sides) if sides is not None else None
        total[truth] = total.get(truth, 0) + 1
        right[truth] = right.get(truth, 0) + (got == truth)
        right_layers[truth] = right_layers.get(truth, 0) + (len(layers) == truth)
        if got != truth or len(layers) != truth:
            print(f"{stem}: {v}: counted {got if got is not None else 'no four legs'} by sides, {len(layers)} by layers")
    for k in sorted(total):
        print(f"{k} bar levels: counted right in {right.get(k, 0)} of {total[k]} by sides, "
              f"{right_layers.get(k, 0)} of {total[k]} by whole layers")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("meshes", nargs="*")
    ap.add_argument("--check", metavar="DATA")
    args = ap.parse_args()
    if args.check:
        return check(args.check)
    if not args.meshes:
        ap.error("give meshes or --check DATA")
    for path in args.meshes:
        if not os.path.isfile(path):
            raise SystemExit(f"error: {path} does not exist")
        sides, layers = count_file(path)
        levels = len(sides) if sides is not None else "-"
        print(f"{path}\t{levels}\t{','.join(sides or []) or '-'}\t{len(layers)}")


if __name__ == "__main__":
    sys.exit(main())
