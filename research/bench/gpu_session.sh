#!/usr/bin/env bash
# The GPU benchmarks in one device call: benchmarks (a), (b) and (c) on the Vulkan GPU against
# PyTorch CUDA on the same GPU with TF32 off, then (a) and (c) again against PyTorch's default
# CUDA math; logs, summary.json and summary_default_math.json under $OUT.
#
# Here, on the build machine (x86-64, Rust, network), from the repository:
#     research/bench/gpu_session.sh prepare [STAGE]
# then one device call whose working tree is STAGE:
#     bash research/bench/gpu_session.sh run
#
# `prepare` writes a stage, a self-contained copy for the device machine, and leaves this
# checkout as it is (nothing untracked, no hooks): STAGE (default: a new temporary directory)
# gets `git archive HEAD` (so commit first) without tests/fixtures (the benches do not read
# it, and with it the tree is over the device tool's 64 MiB transfer limit), the stripped bench
# binaries in .gpu/, the Vulkan loader packages in .gl/ and the ocnn wheel in .whl/ (the
# device machine has PyTorch and no network). STAGE is made an empty git repository, so all of its files are
# untracked and not ignored: they all travel. Without a GPU, `run` still works (on whatever
# Vulkan device and torch device there are: LAS_VK_REFERENCE_DEVICE=cpu), which is how this
# script is checked.
set -euo pipefail
cd "$(dirname "$0")/../.."
BENCHES=(peak occupancy sparse sample)

prepare() {
    local stage=${1:-}
    if [ -z "$stage" ]; then
        stage=$(mktemp -d "${TMPDIR:-/tmp}/lasvk-gpu-stage.XXXXXX")
    elif [ -e "$stage" ] && [ -n "$(ls -A "$stage")" ]; then
        echo "error: stage $stage exists and is not empty" >&2
        exit 1
    fi
    mkdir -p "$stage"
    git archive HEAD | tar -x -C "$stage" --exclude=tests/fixtures
    git -C "$stage" init -q
    mkdir -p "$stage/.gpu"
    cargo bench --no-run -q -p lasvk-benches --message-format=json 2>/dev/null |
        python3 -c '
import json, shutil, sys
stage, want = sys.argv[1], set(sys.argv[2:])
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] in want:
        shutil.copy(m["executable"], stage + "/.gpu/" + m["target"]["name"])
' "$stage" "${BENCHES[@]}"
    for b in "${BENCHES[@]}"; do
        [ -x "$stage/.gpu/$b" ] || { echo "error: bench binary $b was not built" >&2; exit 1; }
        strip "$stage/.gpu/$b"
    done
    local lists
    lists=$(mktemp -d)
    mkdir -p "$stage/.gl" "$lists/partial"
    o=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 "-oDir::State::Lists=$lists")
    apt-get "${o[@]}" update -qq
    (cd "$stage/.gl" && apt-get "${o[@]}" download libvulkan1 >/dev/null)
    rm -rf "$lists"
    python3 -m pip download -q --no-deps --only-binary=:all: -d "$stage/.whl" ocnn==2.3.3
    du -sh "$stage/.gpu" "$stage/.gl" "$stage/.whl"
    echo "stage: $stage ($(du -sb "$stage" --exclude=.git | cut -f1) bytes); make the device call from it:"
    echo "    bash research/bench/gpu_session.sh run"
}

run() {
    local out=${OUT:-target/gpu-session}
    mkdir -p "$out"
    if ls .gl/*.deb >/dev/null 2>&1 && ! ldconfig -p | grep -q libvulkan.so.1; then
        for f in .gl/*.deb; do dpkg -x "$f" /; done
        ldconfig
    fi
    if [ -z "${VK_DRIVER_FILES:-}" ] && [ -f /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json ]; then
        export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
    fi
    if ls .whl/*.whl >/dev/null 2>&1 && ! python3 -c "import ocnn" 2>/dev/null; then
        python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl
        export PYTHONPATH=/tmp/site${PYTHONPATH:+:$PYTHONPATH}
    fi
    if [ -z "${LAS_VK_REFERENCE_DEVICE:-}" ]; then
        LAS_VK_REFERENCE_DEVICE=$(python3 -c "import torch; print('cuda' if torch.cuda.is_available() else 'cpu')")
        export LAS_VK_REFERENCE_DEVICE
    fi
    export PYTHONUNBUFFERED=1
    {
        date -u
        nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>/dev/null || echo "no nvidia-smi"
        echo "reference device: $LAS_VK_REFERENCE_DEVICE"
    } | tee "$out/machine.txt"
    local status=0
    step() {
        local name=$1
        shift
        echo "== $name: $*"
        if ! timeout "${STEP_TIMEOUT:-240}" "$@" >"$out/$name.log" 2>&1; then
            echo "   failed (see $name.log)"
            status=1
        fi
        tail -4 "$out/$name.log"
    }
    step peak .gpu/peak
    step a_occupancy .gpu/occupancy
    step b_sparse .gpu/sparse
    step c_bundled .gpu/sample
    step c_official .gpu/sample --official --steps "${OFFICIAL_STEPS:-50}" --sdf-steps "${OFFICIAL_SDF_STEPS:-20}"
    cp target/perf/summary.json "$out/" 2>/dev/null || true
    if [ "$LAS_VK_REFERENCE_DEVICE" = cuda ]; then
        # The same dense benchmarks against PyTorch's default CUDA math (cuDNN may use TF32).
        export LAS_VK_REFERENCE_CUDA_MATH=default
        step a_occupancy_default_math .gpu/occupancy
        step c_official_default_math .gpu/sample --official --steps "${OFFICIAL_STEPS:-50}" --sdf-steps "${OFFICIAL_SDF_STEPS:-20}"
        cp target/perf/summary.json "$out/summary_default_math.json" 2>/dev/null || true
    fi
    return $status
}

case "${1:-}" in
prepare) prepare "${2:-}" ;;
run) run ;;
*)
    echo "usage: research/bench/gpu_session.sh prepare [STAGE] | run" >&2
    exit 2
    ;;
esac
