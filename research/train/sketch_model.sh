#!/usr/bin/env bash
# The bundled sketch model's pipeline (recipe and metrics: models/README.md):
#   research/train/sketch_model.sh data       # las-vk dataset procedural --meshes
#   research/train/sketch_model.sh sketches   # 50 synthetic sketches per shape (las-vk sketch --dataset)
#   research/train/sketch_model.sh train      # research/train/train_sketch.py (ViT + sketch U-Net)
#   research/train/sketch_model.sh extra      # more tables with 2 and 3 bar levels, merged into $AUG
#   research/train/sketch_model.sh finetune   # its first three fine-tuning stages
#   research/train/sketch_model.sh finetune-bars  # the fourth, on $AUG (`extra`; then WORK=.../finetune-bars)
#   research/train/sketch_model.sh extra-diverse  # 600 more tables with 1-3 bar levels, merged into $AUG2
#   research/train/sketch_model.sh finetune-diverse  # the fifth, on $AUG2 (then WORK=.../finetune-diverse)
#   research/train/sketch_model.sh extra-three  # 600 more tables with 3 bar levels, merged into $AUG3
#   research/train/sketch_model.sh finetune-three  # the sixth, on $AUG3
#   research/train/sketch_model.sh finetune-gap    # the seventh: the sixth's, with --gap-weight 2
#   research/train/sketch_model.sh soup     # the bundled model: the sixth and seventh averaged (then WORK=.../soup)
#   research/train/sketch_model.sh evaluate   # sketch held-out shapes, generate, las-vk eval-sketch
#   research/train/sketch_model.sh demo       # examples/sketches through the model: docs/sketch_*.png
#   research/train/sketch_model.sh bars       # bar levels of samples from every held-out barred table
# Environment: LAS_VK (default: the release binary), DATA (data/procedural), WORK
# (target/sketch), STEPS (2000), PER_CATEGORY (200), EVAL_PER_CATEGORY (20), EXTRA_TABLES (160),
# EXTRA ($DATA-extra), AUG ($DATA-aug), DIVERSE_TABLES (600), EXTRA2 ($DATA-extra2), AUG2
# ($DATA-aug2), THREE_TABLES (600), EXTRA3 ($DATA-extra3), AUG3 ($DATA-aug3), BAR_SEEDS (5),
# BAR_GUIDANCE (3), DEMO_GUIDANCE (3).
set -euo pipefail
LAS_VK=${LAS_VK:-target/release/las-vk}
DATA=${DATA:-data/procedural}
WORK=${WORK:-target/sketch}
STEPS=${STEPS:-2000}
PER_CATEGORY=${PER_CATEGORY:-200}
EVAL_PER_CATEGORY=${EVAL_PER_CATEGORY:-20}
CATEGORIES="chair table car airplane rifle"
EXTRA=${EXTRA:-$DATA-extra}
AUG=${AUG:-$DATA-aug}
EXTRA2=${EXTRA2:-$DATA-extra2}
AUG2=${AUG2:-$DATA-aug2}
EXTRA3=${EXTRA3:-$DATA-extra3}
AUG3=${AUG3:-$DATA-aug3}
# Stages 6 and 7 draw the tables with 1, 2 and 3 bar levels about equally often ($AUG3 has about
# 220, 290 and 890 of them) and the tables without bars 3x.
THREE_DRAWS=(--oversample table:3 --oversample "table/1 bar:3" --oversample "table/2 bar:2.4" --oversample "table/3 bar:0.8")
# draw_sketches ROOT CATEGORY STEM...: the 50 training sketches of each shape (skipping done ones).
draw_sketches() {
    local root=$1 c=$2 stem out; shift 2
    for stem in "$@"; do
        out="$root/sketches/$c/$stem"
        [ -f "$out/cameras.tsv" ] || "$LAS_VK" sketch "$root/$c/$stem.obj" --dataset -o "$out" > /dev/null
    done
}
# fine_tune OUT DATA STEPS LR SEED INIT INIT_VIT OVERSAMPLE...: train_sketch.py from an exported model.
fine_tune() {
    local out=$1 data=$2 steps=$3 lr=$4 seed=$5 init=$6 init_vit=$7; shift 7
    mkdir -p "$(dirname "$out")"
    python3 research/train/train_sketch.py --data "$data" --out "$out" --steps "$steps" --batch 16 --lr "$lr" \
        --threads 2 --seed "$seed" --save-every 200 "$@" --init "$init" --init-vit "$init_vit"
}
# merge_tables BASE EXTRA_ROOT PREFIX OUT: OUT = BASE plus EXTRA_ROOT's training tables, by
# symlinks (the extra stems get PREFIX_ so they cannot clash with BASE's; held-out lists stay
# BASE's). BASE may itself be such a merge.
merge_tables() {
    local base=$1 extra=$2 prefix=$3 out=$4 c f d stem
    base=$(realpath "$base") extra=$(realpath "$extra")
    rm -rf "$out"
    mkdir -p "$out/table" "$out/sketches/table"
    for c in $CATEGORIES; do
        [ "$c" = table ] && continue
        ln -s "$(realpath "$base/$c")" "$out/$c"
        ln -s "$(realpath "$base/sketches/$c")" "$out/sketches/$c"
        for f in train.lst heldout.lst variants.tsv; do ln -s "$(realpath "$base/${c}_$f")" "$out/${c}_$f"; done
    done
    # By name: a merged BASE's links point at files of other names.
    for f in "$base"/table/*; do ln -s "$(realpath "$f")" "$out/table/$(basename "$f")"; done
    for d in "$base"/sketches/table/*; do ln -s "$(realpath "$d")" "$out/sketches/table/$(basename "$d")"; done
    for stem in $(cat "$extra/table_train.lst"); do
        local new=table_${prefix}_${stem#table_}
        ln -s "$extra/table/$stem.npy" "$out/table/$new.npy"
        ln -s "$extra/table/$stem.obj" "$out/table/$new.obj"
        ln -s "$extra/sketches/table/$stem" "$out/sketches/table/$new"
    done
    cp "$base/table_heldout.lst" "$out/"
    { cat "$base/table_train.lst"; sed "s/^table_/table_${prefix}_/" "$extra/table_train.lst"; } > "$out/table_train.lst"
    { cat "$base/table_variants.tsv"; tail -n +2 "$extra/table_variants.tsv" | sed "s/^table_/table_${prefix}_/"; } \
        > "$out/table_variants.tsv"
    echo "$out: $(wc -l < "$out/table_train.lst") training tables:"
    grep -wF -f "$out/table_train.lst" "$out/table_variants.tsv" | cut -f2 | sort | uniq -c
}
# add_tables STEP EXTRA COUNT SEED BASE PREFIX OUT VARIANT...: COUNT four-legged tables of SEED
# whose variant names contain one of the VARIANTs, in EXTRA with their sketches, and OUT = BASE
# plus them (merge_tables).
add_tables() {
    local step=$1 extra=$2 count=$3 seed=$4 base=$5 prefix=$6 out=$7 v variants=(); shift 7
    for v in "$@"; do variants+=(--variant "$v"); done
    "$LAS_VK" dataset procedural --out "$extra" --categories table --per-category "$count" --held-out 0 \
        --seed "$seed" --meshes --table-bar-levels 3 "${variants[@]}"
    draw_sketches "$extra" table $(cat "$extra/table_train.lst")
    echo "table ($step): sketches done"
    merge_tables "$base" "$extra" "$prefix" "$out"
}
# need_file FILE STEP [ALTERNATIVE]: fail unless FILE exists (STEP makes it).
need_file() {
    [ -f "$1" ] || { echo "error: $1 is missing (run $0 $2 first${3:+, or $3})" >&2; exit 1; }
}
case "${1:-}" in
data)
    "$LAS_VK" dataset procedural --out "$DATA" --per-category "$PER_CATEGORY" --held-out 100 --seed 0 --meshes \
        --table-bar-levels 3
    ;;
sketches)
    for c in $CATEGORIES; do
        # Training shapes, and the held-out ones the evaluation uses.
        draw_sketches "$DATA" "$c" $(cat "$DATA/${c}_train.lst") $(head -n "$EVAL_PER_CATEGORY" "$DATA/${c}_heldout.lst")
        echo "$c: sketches done"
    done
    ;;
extra)
    # The 3-level bar sketch needs more than the 9 training tables of $DATA that have three
    # levels: EXTRA_TABLES more four-legged tables with 2 or 3 levels from another seed, with
    # their sketches, and $AUG = $DATA plus them.
    add_tables extra "$EXTRA" "${EXTRA_TABLES:-160}" 1 "$DATA" s1 "$AUG" "2 bar levels" "3 bar levels"
    ;;
extra-diverse)
    # The bundled model draws the levels of its training tables' sketches and not those of
    # held-out ones (an earlier run, in git history): DIVERSE_TABLES more four-legged tables with 1 to 3
    # levels from a third seed, and $AUG2 = $AUG plus them.
    need_file "$AUG/table_train.lst" extra
    add_tables extra-diverse "$EXTRA2" "${DIVERSE_TABLES:-600}" 2 "$AUG" s2 "$AUG2" "bar level"
    ;;
extra-three)
    # Three bar levels are still drawn only on the model's own training tables (an earlier run):
    # THREE_TABLES more four-legged tables with 3 levels from a fourth seed, and $AUG3 = $AUG2
    # plus them.
    need_file "$AUG2/table_train.lst" extra-diverse
    add_tables extra-three "$EXTRA3" "${THREE_TABLES:-600}" 3 "$AUG2" s3 "$AUG3" "3 bar levels"
    ;;
train)
    mkdir -p "$WORK"
    python3 research/train/train_sketch.py --data "$DATA" --out "$WORK/occupancy.safetensors" --steps "$STEPS" \
        --batch 16 --lr 3e-4 --threads 2 --seed 0
    ;;
finetune)
    # The bundled model's stages 1-3 (models/README.md, recipe), each starting from
    # the one before: tables drawn more often, then the tables with stacked bars, then those
    # with 2 and 3 levels most. Starts from $WORK/occupancy.safetensors (`train`), or from
    # INIT / INIT_VIT; the weights end up in $WORK/finetune/occupancy.safetensors, where
    # `finetune-bars` starts.
    init=${INIT:-$WORK/occupancy.safetensors} init_vit=${INIT_VIT:-${init%.safetensors}.vit.safetensors}
    stage() {  # stage N STEPS SEED OVERSAMPLE...
        local steps=$2 seed=$3 out="$WORK/finetune/stage$1/occupancy.safetensors"; shift 3
        fine_tune "$out" "$DATA" "$steps" 2e-4 "$seed" "$init" "$init_vit" "$@"
        init=$out init_vit=${out%.safetensors}.vit.safetensors
    }
    stage 1 1000 1 --oversample table:3
    stage 2 800 2 --oversample table:2 --oversample table/bar:10
    stage 3 800 3 --oversample table:2 --oversample table/bar:8 --oversample "table/2 bar:12" --oversample "table/3 bar:20"
    cp "$init" "$WORK/finetune/occupancy.safetensors"
    cp "$init_vit" "$WORK/finetune/occupancy.vit.safetensors"
    ;;
finetune-bars)
    # The bundled model's fourth stage (models/README.md, recipe): from
    # `finetune`'s output (or INIT / INIT_VIT), 1000 steps at lr 1e-4 on $AUG (`extra`), the
    # tables with 2 and 3 bar levels drawn 4x and 6x. Output in $WORK/finetune-bars (evaluate /
    # demo / bars take WORK=$WORK/finetune-bars).
    init=${INIT:-$WORK/finetune/occupancy.safetensors} init_vit=${INIT_VIT:-${init%.safetensors}.vit.safetensors}
    need_file "$AUG/table_train.lst" extra
    need_file "$init" finetune "set INIT"
    fine_tune "$WORK/finetune-bars/occupancy.safetensors" "$AUG" 1000 1e-4 5 "$init" "$init_vit" \
        --oversample table:2 --oversample table/bar:3 --oversample "table/2 bar:4" --oversample "table/3 bar:6"
    ;;
finetune-diverse)
    # The fifth stage (models/README.md, recipe): from
    # `finetune-bars`'s output (or INIT / INIT_VIT), 1000 steps at lr 1e-4 on $AUG2
    # (`extra-diverse`), the tables without bars drawn 3x (the barred ones are most of $AUG2's
    # tables). Output in $WORK/finetune-diverse.
    init=${INIT:-$WORK/finetune-bars/occupancy.safetensors} init_vit=${INIT_VIT:-${init%.safetensors}.vit.safetensors}
    need_file "$AUG2/table_train.lst" extra-diverse
    need_file "$init" finetune-bars "set INIT"
    fine_tune "$WORK/finetune-diverse/occupancy.safetensors" "$AUG2" 1000 1e-4 11 "$init" "$init_vit" \
        --oversample table:3 --oversample table/bar:1
    ;;
finetune-three)
    # The sixth stage (models/README.md, recipe): from `finetune-diverse`'s output
    # (or INIT / INIT_VIT), 1500 steps at lr 1e-4 on $AUG3 (`extra-three`), THREE_DRAWS.
    # Output in $WORK/finetune-three.
    init=${INIT:-$WORK/finetune-diverse/occupancy.safetensors} init_vit=${INIT_VIT:-${init%.safetensors}.vit.safetensors}
    need_file "$AUG3/table_train.lst" extra-three
    need_file "$init" finetune-diverse "set INIT"
    fine_tune "$WORK/finetune-three/occupancy.safetensors" "$AUG3" 1500 1e-4 13 "$init" "$init_vit" "${THREE_DRAWS[@]}"
    ;;
finetune-gap)
    # The seventh stage (models/README.md): from `finetune-three`'s output (or INIT / INIT_VIT),
    # 1000 steps at lr 1e-4 on $AUG3 with the same draws and the loss weighed 3x at the
    # targets' narrow gaps (--gap-weight 2). Output in $WORK/finetune-gap.
    init=${INIT:-$WORK/finetune-three/occupancy.safetensors} init_vit=${INIT_VIT:-${init%.safetensors}.vit.safetensors}
    need_file "$AUG3/table_train.lst" extra-three
    need_file "$init" finetune-three "set INIT"
    fine_tune "$WORK/finetune-gap/occupancy.safetensors" "$AUG3" 1000 1e-4 14 "$init" "$init_vit" "${THREE_DRAWS[@]}" \
        --gap-weight 2
    ;;
soup)
    # The bundled model: the sixth and seventh stages' weights averaged, ViT and U-Net alike
    # (research/train/blend_weights.py --t 0.5). Output in $WORK/soup.
    for stage in finetune-three finetune-gap; do
        need_file "$WORK/$stage/occupancy.safetensors" "$stage"
    done
    mkdir -p "$WORK/soup"
    for f in occupancy.safetensors occupancy.vit.safetensors; do
        python3 research/train/blend_weights.py "$WORK/finetune-three/$f" "$WORK/finetune-gap/$f" --t 0.5 -o "$WORK/soup/$f"
    done
    ;;
evaluate)
    # Held-out shapes sketched from exactly side-left (azimuth 45, elevation 20; the dataset's
    # sketches are jittered, so their cameras differ from the view the scores are taken
    # from), generated with the sketch model and the bundled SDF model, scored by silhouette
    # IoU and Sketch-CD; the meshes stay in the grid frame (the frame the sketches were drawn
    # in). The held-out shape itself is scored against its sketch too (the metric's ceiling).
    for c in $CATEGORIES; do
        for stem in $(head -n "$EVAL_PER_CATEGORY" "$DATA/${c}_heldout.lst"); do
            sketch="$DATA/sketches/$c/$stem/side-left.png"
            [ -f "$sketch" ] || "$LAS_VK" sketch "$DATA/$c/$stem.obj" --view side-left -o "$sketch" > /dev/null
            mkdir -p "$WORK/samples/$c/$stem"
            "$LAS_VK" eval-sketch --sketch "$sketch" --view side-left "$DATA/$c/$stem.obj" \
                --out "$WORK/samples/$c/$stem/truth.json" > /dev/null
            # An empty occupancy grid (no shape at all) scores IoU 0: note it and go on.
            if ! "$LAS_VK" sample --model "$WORK/occupancy.safetensors" --model models/sdf.safetensors \
                --vit "$WORK/occupancy.vit.safetensors" --sketch "$sketch" --view side-left \
                --grid-frame --out "$WORK/samples/$c/$stem" > /dev/null; then
                echo "$c/$stem: no shape generated (IoU 0)"
                continue
            fi
            "$LAS_VK" eval-sketch --sketch "$sketch" --view side-left "$WORK/samples/$c/$stem"/*.glb \
                --out "$WORK/samples/$c/$stem/scores.json" | tail -1
        done
    done
    python3 research/train/sketch_scores.py --data "$DATA" --work "$WORK" --per-category "$EVAL_PER_CATEGORY"
    ;;
demo)
    # Every committed example sketch, 5 seeds each (one batch), in the grid frame so that each
    # sample can be re-drawn from the input's view next to its shaded preview; guidance 3 and
    # every component (the better setting for this model, see models/README.md).
    model=(--model "$WORK/occupancy.safetensors" --model models/sdf.safetensors --vit "$WORK/occupancy.vit.safetensors")
    for spec in chair_side-left:side-left table_side-left:side-left car_side-left:side-left \
        airplane_side-left:side-left rifle_side-left:side-left chair_front:front chair_hand:side-left \
        table_hand:side-left car_hand:side-left table_bars_1:side-left table_bars_2:side-left \
        table_bars_3:side-left table_bars_3_tall:side-left; do
        name=${spec%%:*} view=${spec#*:} out="$WORK/demo/$name"
        rm -rf "$out"
        "$LAS_VK" sample "${model[@]}" --sketch "examples/sketches/$name.png" --view "$view" --num 5 --seed 0 \
            --guidance "${DEMO_GUIDANCE:-3}" --keep-all --grid-frame --preview --out "$out" | tail -n 1
        for g in "$out"/*.glb; do
            "$LAS_VK" sketch "$g" --view "$view" -o "${g%.glb}_sketch.png" > /dev/null
        done
        "$LAS_VK" eval-sketch --sketch "examples/sketches/$name.png" --view "$view" "$out"/*.glb | tail -n 1
    done
    # Bar levels of every bar-demo sample (research/train/count_bar_levels.py: path, levels, bar/slab).
    for spec in table_bars_1:1 table_bars_2:2 table_bars_3:3 table_bars_3_tall:3; do
        name=${spec%%:*}
        echo "$name (the sketch's table has ${spec#*:} level(s)):"
        python3 research/train/count_bar_levels.py "$WORK/demo/$name"/*.glb
    done
    rows=()
    add() { rows+=(--row "$1" "examples/sketches/$2.png" "$WORK/demo/$2"); }
    add "1 bar level" table_bars_1; add "2 bar levels" table_bars_2; add "3 bar levels" table_bars_3
    add "3 bar levels, tall table" table_bars_3_tall
    python3 research/train/sketch_sheet.py -o docs/sketch_bars.png "${rows[@]}"
    rows=()
    add chair chair_side-left; add table table_side-left; add car car_side-left
    add airplane airplane_side-left; add rifle rifle_side-left; add "chair, front" chair_front
    python3 research/train/sketch_sheet.py -o docs/sketch_examples.png "${rows[@]}"
    rows=()
    add "chair, hand-placed strokes" chair_hand; add "table, hand-placed strokes" table_hand
    add "car, hand-placed strokes" car_hand
    python3 research/train/sketch_sheet.py -o docs/sketch_hand.png "${rows[@]}"
    ;;
bars)
    # Local control over every held-out four-legged table with bars (not only the demo's
    # three): its exact side-left sketch, BAR_SEEDS samples at guidance BAR_GUIDANCE (3) with
    # every component, and the bar levels counted in each sample (by sides) against the table's own.
    model=(--model "$WORK/occupancy.safetensors" --model models/sdf.safetensors --vit "$WORK/occupancy.vit.safetensors")
    : > "$WORK/bars.tsv"
    for stem in $(cat "$DATA/table_heldout.lst"); do
        variant=$(awk -F'\t' -v s="$stem" '$1 == s { print $2 }' "$DATA/table_variants.tsv")
        case "$variant" in "four-legs, "[123]" bar level"*) ;; *) continue ;; esac
        levels=${variant#four-legs, }; levels=${levels%% *}
        sketch="$DATA/sketches/table/$stem/side-left.png" out="$WORK/bars/$stem"
        mkdir -p "$(dirname "$sketch")"
        [ -f "$sketch" ] || "$LAS_VK" sketch "$DATA/table/$stem.obj" --view side-left -o "$sketch" > /dev/null
        rm -rf "$out"
        "$LAS_VK" sample "${model[@]}" --sketch "$sketch" --view side-left --num "${BAR_SEEDS:-5}" --seed 0 \
            --guidance "${BAR_GUIDANCE:-3}" --keep-all --grid-frame --out "$out" > /dev/null
        python3 research/train/count_bar_levels.py "$out"/*.glb | awk -v s="$stem" -v n="$levels" -F'\t' \
            '{ print s "\t" n "\t" $2 "\t" $3 }' >> "$WORK/bars.tsv"
        echo "$stem ($levels): $(awk -v s="$stem" -F'\t' '$1 == s { printf "%s ", $3 }' "$WORK/bars.tsv")"
    done
    awk -F'\t' '{ n[$2]++; ok[$2] += ($2 == $3) } END { for (k in n) printf "%s bar level(s): %d of %d samples counted right\n", k, ok[k], n[k] }' \
        "$WORK/bars.tsv" | sort
    ;;
*)
    echo "usage: $0 data|sketches|extra|extra-diverse|extra-three|train|finetune|finetune-bars|finetune-diverse|finetune-three|finetune-gap|soup|evaluate|demo|bars" >&2
    exit 2
    ;;
esac
