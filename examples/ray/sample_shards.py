"""One las-vk request split across a Ray cluster: shard I of K generates the seeds s with
s mod K == I, each seed as its own one-shape call, so a seed gives the same mesh whatever
the sharding. Each shard is one `ray.remote` task holding one `las_vk.Session`; the
driver writes `manifest.jsonl` (one JSON line per shape) once every shard has returned.

    python examples/ray/sample_shards.py --seeds 0..63 --shards 8 --category chair --out shapes
    python examples/ray/sample_shards.py --address auto --gpus-per-shard 1 ...  # a cluster

Needs `pip install ray` and the las_vk package on every node.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from typing import Any, Dict, List, Optional, Sequence

import ray
from ray import cloudpickle

if __name__ != "__main__":
    # Imported by a driver (e.g. the test): ship this module's tasks by value, so workers
    # need las_vk but not this file on their path.
    cloudpickle.register_pickle_by_value(sys.modules[__name__])

MAX_SEEDS = 1_000_000


def parse_seeds(text: str) -> List[int]:
    """"A..B" (inclusive) or "a,b,c" (no duplicates), each 0 .. 2**64 - 1."""
    try:
        if ".." in text:
            a, b = (int(x) for x in text.split("..", 1))
            if b < a:
                raise ValueError(f"seeds {text}: the range is empty")
            seeds = list(range(a, min(b, a + MAX_SEEDS) + 1))
            if b - a + 1 > MAX_SEEDS:
                raise ValueError(f"seeds {text}: more than {MAX_SEEDS} seeds")
        else:
            seeds = [int(x) for x in text.split(",")]
    except ValueError as e:
        raise ValueError(str(e) if "seeds" in str(e) else f"seeds `{text}`: give A..B or a,b,c") from None
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds `{text}`: a seed is listed twice")
    if any(not 0 <= s < 1 << 64 for s in seeds):
        raise ValueError(f"seeds `{text}`: each seed must be 0 .. 2**64 - 1")
    return seeds


def shard_seeds(seeds: Sequence[int], index: int, count: int) -> List[int]:
    """The seeds of shard `index` of `count`."""
    return [s for s in seeds if s % count == index]


@ray.remote
def sample_shard(
    index: int, count: int, seeds: Sequence[int], out: str, request: Dict[str, Any], fmt: str = "glb"
) -> List[Dict[str, Any]]:
    """Generates and saves shard `index`'s shapes; returns their manifest records."""
    import las_vk

    gpus = ray.get_gpu_ids()
    # Ray's GPU ids follow CUDA's order; Vulkan's usually agrees on one-vendor nodes.
    device = str(int(gpus[0])) if gpus else None
    records = []
    with las_vk.Session(device=device) as session:
        for seed in shard_seeds(seeds, index, count):
            t0 = time.monotonic()
            mesh = session.sample(seed=seed, num=1, **request)[0]
            path = os.path.join(out, f"{mesh.name}.{fmt}")
            mesh.save(path)
            records.append(
                dict(
                    file=os.path.basename(path),
                    seed=seed,
                    category=request.get("category"),
                    sketch=None if request.get("sketch") is None else str(request["sketch"]),
                    settings={k: v for k, v in request.items() if k not in ("category", "sketch")},
                    shard=f"{index}/{count}",
                    device=session.device,
                    triangles=int(len(mesh.faces)),
                    seconds=round(time.monotonic() - t0, 3),
                )
            )
    return records


def run(
    seeds: Sequence[int],
    shards: int,
    out: str,
    request: Dict[str, Any],
    fmt: str = "glb",
    gpus_per_shard: float = 0,
    timeout_s: Optional[float] = None,
) -> List[Dict[str, Any]]:
    """Runs every shard (ray.init must have been called); writes out/manifest.jsonl (by the
    driver alone, through a temporary file and a rename) and returns its records by seed."""
    if not 1 <= shards <= 4096:
        raise ValueError(f"shards {shards}: give 1 to 4096")
    os.makedirs(out, exist_ok=True)
    task = sample_shard.options(num_gpus=gpus_per_shard)
    refs = [task.remote(i, shards, list(seeds), out, request, fmt) for i in range(shards)]
    records = sorted((r for part in ray.get(refs, timeout=timeout_s) for r in part), key=lambda r: r["seed"])
    fd, tmp = tempfile.mkstemp(dir=out, prefix=".manifest-", suffix=".jsonl")
    with os.fdopen(fd, "w") as f:
        for r in records:
            f.write(json.dumps(r) + "\n")
    os.replace(tmp, os.path.join(out, "manifest.jsonl"))
    return records


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--address", help="Ray cluster address (default: start a local instance)")
    p.add_argument("--seeds", default="0..7", help="A..B (inclusive) or a,b,c")
    p.add_argument("--shards", type=int, default=2)
    p.add_argument("--gpus-per-shard", type=float, default=0, help="e.g. 1: one GPU per shard")
    p.add_argument("--category", default=None)
    p.add_argument("--sketch", default=None)
    p.add_argument("--view", default=None)
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--sdf-steps", type=int, default=20)
    p.add_argument("--guidance", type=float, default=1.0)
    p.add_argument("--format", default="glb", choices=["glb", "obj", "ply"])
    p.add_argument("--out", default="samples")
    a = p.parse_args()
    try:
        seeds = parse_seeds(a.seeds)
    except ValueError as e:
        p.error(str(e))
    request = dict(steps=a.steps, sdf_steps=a.sdf_steps, guidance=a.guidance)
    if a.sketch:
        request.update(sketch=a.sketch, view=a.view)
    else:
        request.update(category=a.category or "chair")
    ray.init(address=a.address, include_dashboard=False)
    records = run(seeds, a.shards, a.out, request, a.format, a.gpus_per_shard)
    print(f"{len(records)} shapes in {a.out} (manifest.jsonl)")


if __name__ == "__main__":
    main()
