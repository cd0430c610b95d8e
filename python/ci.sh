#!/usr/bin/env bash
# CI for the Python package, the Blender add-on and the Ray example, from the repository
# root: bash python/ci.sh. Installs what it needs (pip: maturin, pytest, numpy, pillow,
# trimesh, tqdm, ray; apt: blender), builds the abi3 wheel once with pip (the documented
# install path), installs it for this Python and into a folder for Blender's Python, then runs
# pytest (python/tests, examples/ray) and the headless Blender test.
#
# The wheel builds in the workspace's target/ (python/ is a workspace member), so after
# `cargo test --workspace --release` only pyo3 and the binding crate compile.
# Every Vulkan context of the tests runs with the validation layer (LAS_VK_VALIDATION=1).
# pytest runs in a private network namespace when `unshare -n` is allowed (root): the local
# Ray instance then has only the loopback interface to bind to.
set -euo pipefail
cd "$(dirname "$0")/.."

work="$(mktemp -d "${TMPDIR:-/tmp}/las-vk-py-ci.XXXXXX")"
trap 'rm -rf "$work"' EXIT
t0=$SECONDS
step() { echo "== $* ($((SECONDS - t0)) s)"; }

step "installing Python tools"
python3 -m pip install --quiet --disable-pip-version-check maturin pytest numpy pillow trimesh tqdm ray

if ! command -v blender >/dev/null; then
    step "installing blender (apt)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends blender >/dev/null
fi

step "building the las_vk wheel (pip wheel ./python)"
nice -n 19 python3 -m pip wheel --quiet --disable-pip-version-check --no-deps --no-build-isolation ./python -w "$work/wheels"
wheel="$(ls "$work"/wheels/las_vk-*.whl)"
python3 -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps "$wheel"

export LAS_VK_VALIDATION=1 RAY_USAGE_STATS_ENABLED=0
step "pytest"
pytest_cmd=(python3 -m pytest -q -p no:cacheprovider python/tests examples/ray)
if unshare -n true 2>/dev/null; then
    unshare -n sh -c 'ip link set lo up 2>/dev/null || true; exec "$@"' sh nice -n 19 "${pytest_cmd[@]}"
else
    nice -n 19 "${pytest_cmd[@]}"
fi

step "installing las_vk for Blender's Python"
blender_py="$(blender -b --factory-startup --python-expr 'import sys; print("PYVER=%d.%d" % sys.version_info[:2])' 2>/dev/null | sed -n 's/^PYVER=//p')"
site="$work/blender-site"
python3 -m pip install --quiet --disable-pip-version-check --no-deps --target "$site" "$wheel"
if ! blender -b --factory-startup --python-exit-code 1 --python-expr 'import numpy' >/dev/null 2>&1; then
    python3 -m pip install --quiet --disable-pip-version-check --target "$site" \
        --python-version "$blender_py" --implementation cp --only-binary=:all: numpy
fi

step "headless Blender test (Blender's Python $blender_py)"
mkdir -p "$work/blender-scripts"
LAS_VK_BLENDER_SITE="$site" BLENDER_USER_SCRIPTS="$work/blender-scripts" \
    nice -n 19 blender -b --factory-startup --python-exit-code 1 --python integrations/blender/test_addon.py

step "python/ci.sh passed"
