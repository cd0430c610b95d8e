#!/usr/bin/env bash
# The bundled default model, reproducibly: data, training, evaluation and previews, exactly as
# recorded in models/README.md. Run from the repository root; each stage can run alone:
#
#   research/train/bundled_model.sh data       # procedural shapes (seed 0), ~1 min, 12 GB
#   research/train/bundled_model.sh train      # both stages, concurrently, 1 thread each
#   research/train/bundled_model.sh evaluate   # 20 samples per category, eval + baseline
#   research/train/bundled_model.sh previews   # docs/previews/*.png
#
# Environment: DATA (default data/procedural), WORK (default target/bundled: checkpoints,
# logs, samples), GUIDANCE (default 1, as recorded in models/README.md).
set -euo pipefail
DATA=${DATA:-data/procedural}
WORK=${WORK:-target/bundled}
GUIDANCE=${GUIDANCE:-1}
LAS_VK=${LAS_VK:-target/release/las-vk}
CATEGORIES="chair table car airplane rifle"
mkdir -p "$WORK"

build() { cargo build --release -p lasvk-tools --bin las-vk; }

case "${1:-}" in
data)
    build
    "$LAS_VK" dataset procedural --out "$DATA" --seed 0 --per-category 200 --held-out 100
    ;;
train)
    # Occupancy and SDF stages concurrently, one thread each. The SDF stage ran in two phases:
    # 1250 steps on the official target, then (resumed, another data seed) with the target
    # offset by half a 64^3 cell, after samples showed thin parts (wings, legs) vanishing at
    # 64^3 leaves (models/README.md).
    python3 research/train/train_occupancy.py --data "$DATA" --out "$WORK/occupancy.safetensors" \
        --base 8 --attention 4 --heads 4 --batch 16 --lr 3e-4 --steps 2000 --threads 1 --seed 0 \
        --save-every 250 > "$WORK/occupancy.log" 2>&1 &
    (
        python3 research/train/train_sdf.py --data "$DATA" --out "$WORK/sdf.safetensors" \
            --base 8 --batch 4 --lr 3e-4 --steps 1250 --threads 1 --seed 0 --save-every 250
        python3 research/train/train_sdf.py --data "$DATA" --out "$WORK/sdf.safetensors" \
            --base 8 --batch 4 --lr 3e-4 --steps 3000 --threads 1 --seed 1 --save-every 250 \
            --surface-offset 0.015625 --resume "$WORK/sdf.safetensors.train.pt"
    ) > "$WORK/sdf.log" 2>&1 &
    wait
    cp "$WORK/occupancy.safetensors" "$WORK/sdf.safetensors" models/
    ;;
evaluate)
    build
    for c in $CATEGORIES; do
        "$LAS_VK" sample --category "$c" --num 20 --seed 1 --guidance "$GUIDANCE" --out "$WORK/samples/$c"
    done
    "$LAS_VK" eval "$WORK/samples" "$DATA" --reference-split heldout --max-reference 100 \
        --out "$WORK/eval.json" | tee "$WORK/eval.txt"
    # Baseline: 20 training shapes per category against the same held-out shapes.
    "$LAS_VK" eval "$DATA" "$DATA" --generated-split train --max-generated 20 \
        --reference-split heldout --max-reference 100 --out "$WORK/baseline.json" | tee "$WORK/baseline.txt"
    ;;
previews)
    build
    mkdir -p docs/previews
    for c in $CATEGORIES; do
        "$LAS_VK" render "$WORK/samples/$c/${c}_0001_"{0..7}.glb --size 256 --columns 4 -o "docs/previews/$c.png"
    done
    "$LAS_VK" render $(for c in $CATEGORIES; do echo "$WORK/samples/$c/${c}_0001_"{0..3}.glb; done) \
        --size 200 --columns 4 -o docs/previews/all.png
    ;;
*)
    echo "usage: $0 data|train|evaluate|previews" >&2
    exit 2
    ;;
esac
