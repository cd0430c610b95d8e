#!/usr/bin/env python3
"""Per-category means of the sketch evaluation (research/train/sketch_model.sh evaluate) as a
Markdown table: the generated meshes' IoU (mask of the sketch vs mask of the mesh's own
drawing), raw-silhouette IoU and Sketch-CD against their input sketches, and the held-out
shapes' own raw-silhouette IoU (that metric's ceiling; their mask IoU is 1 by construction).
A shape whose sample produced no mesh counts as IoU 0 (and is left out of Sketch-CD).

    python3 research/train/sketch_scores.py [--data data/procedural] [--work target/sketch] [--per-category 20]
"""

import argparse
import json
import os


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="data/procedural")
    ap.add_argument("--work", default="target/sketch")
    ap.add_argument("--per-category", type=int, default=20)
    args = ap.parse_args()
    print("| category | shapes | IoU | silhouette IoU | Sketch-CD | held-out shape's silhouette IoU |")
    print("|---|---|---|---|---|---|")
    total = {"iou": [], "sil": [], "cd": [], "tsil": []}
    for c in ["chair", "table", "car", "airplane", "rifle"]:
        with open(os.path.join(args.data, f"{c}_heldout.lst")) as f:
            stems = f.read().split()[: args.per_category]
        got = {"iou": [], "sil": [], "cd": [], "tsil": []}
        for stem in stems:
            folder = os.path.join(args.work, "samples", c, stem)
            truth = os.path.join(folder, "truth.json")
            if os.path.exists(truth):
                t = json.load(open(truth))
                got["tsil"].append(t["mean_silhouette_iou"])
            scores = os.path.join(folder, "scores.json")
            if os.path.exists(scores):
                s = json.load(open(scores))
                got["iou"].append(s["mean_iou"])
                got["sil"].append(s["mean_silhouette_iou"])
                got["cd"].append(s["mean_sketch_cd"])
            else:
                got["iou"].append(0.0)
                got["sil"].append(0.0)

        def mean(v):
            return sum(v) / len(v) if v else float("nan")

        print(f"| {c} | {len(stems)} | {mean(got['iou']):.3f} | {mean(got['sil']):.3f} | {mean(got['cd']):.4f} | "
              f"{mean(got['tsil']):.3f} |")
        for k in total:
            total[k] += got[k]
    m = {k: sum(v) / len(v) if v else float("nan") for k, v in total.items()}
    print(f"| **mean** | {len(total['iou'])} | **{m['iou']:.3f}** | {m['sil']:.3f} | {m['cd']:.4f} | {m['tsil']:.3f} |")


if __name__ == "__main__":
    main()
