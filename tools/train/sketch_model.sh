#!/usr/bin/env bash
# The default sketch model's pipeline (not yet trained to completion; see models/README.md):
#   tools/train/sketch_model.sh data       # las-vk dataset procedural --meshes
#   tools/train/sketch_model.sh sketches   # 50 synthetic sketches per shape (las-vk sketch --dataset)
#   tools/train/sketch_model.sh train      # tools/train/train_sketch.py (ViT + sketch U-Net)
#   tools/train/sketch_model.sh evaluate   # sketch held-out shapes, generate, las-vk eval-sketch
# Environment: LAS_VK (default: the release binary), DATA (data/procedural), WORK
# (target/sketch), STEPS (2000), PER_CATEGORY (200), EVAL_PER_CATEGORY (20).
set -euo pipefail
LAS_VK=${LAS_VK:-target/release/las-vk}
DATA=${DATA:-data/procedural}
WORK=${WORK:-target/sketch}
STEPS=${STEPS:-2000}
PER_CATEGORY=${PER_CATEGORY:-200}
EVAL_PER_CATEGORY=${EVAL_PER_CATEGORY:-20}
CATEGORIES="chair table car airplane rifle"
case "${1:-}" in
data)
    "$LAS_VK" dataset procedural --out "$DATA" --per-category "$PER_CATEGORY" --held-out 100 --seed 0 --meshes \
        --table-bar-levels 3
    ;;
sketches)
    for c in $CATEGORIES; do
        # Training shapes, and the held-out ones the evaluation uses.
        for stem in $(cat "$DATA/${c}_train.lst") $(head -n "$EVAL_PER_CATEGORY" "$DATA/${c}_heldout.lst"); do
            out="$DATA/sketches/$c/$stem"
            [ -f "$out/cameras.tsv" ] || "$LAS_VK" sketch "$DATA/$c/$stem.obj" --dataset -o "$out" > /dev/null
        done
        echo "$c: sketches done"
    done
    ;;
train)
    mkdir -p "$WORK"
    python3 tools/train/train_sketch.py --data "$DATA" --out "$WORK/occupancy.safetensors" --steps "$STEPS" \
        --batch 16 --lr 3e-4 --threads 2 --seed 0
    ;;
evaluate)
    # Held-out shapes sketched from side-left (their nominal-view sketch 1_0), generated with
    # the sketch model and the bundled SDF model, scored by silhouette IoU and Sketch-CD; the
    # meshes stay in the grid frame (the frame the sketches were drawn in).
    for c in $CATEGORIES; do
        for stem in $(head -n "$EVAL_PER_CATEGORY" "$DATA/${c}_heldout.lst"); do
            sketch="$DATA/sketches/$c/$stem/1_0.png"
            # An empty occupancy grid (no shape at all) scores IoU 0: note it and go on.
            if ! "$LAS_VK" sample --model "$WORK/occupancy.safetensors" --model models/sdf.safetensors \
                --vit "$WORK/occupancy.vit.safetensors" --sketch "$sketch" --view side-left \
                --grid-frame --out "$WORK/samples/$c/$stem" > /dev/null; then
                echo "$c/$stem: no shape generated (IoU 0)"
                continue
            fi
            "$LAS_VK" eval-sketch --sketch "$sketch" --view side-left "$WORK/samples/$c/$stem"/*.glb \
                --json "$WORK/samples/$c/$stem/scores.json" | tail -1
        done
    done
    ;;
*)
    echo "usage: $0 data|sketches|train|evaluate" >&2
    exit 2
    ;;
esac
