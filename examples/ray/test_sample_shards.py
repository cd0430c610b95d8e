"""The Ray example on a local, loopback-only Ray instance: 2 shards x 1 seed, 2 + 2 steps;
each seed's mesh equals a direct las_vk.sample call's."""

import json
import os
import sys

import numpy as np
import pytest

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
ray = pytest.importorskip("ray")
trimesh = pytest.importorskip("trimesh")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import sample_shards  # noqa: E402

import las_vk  # noqa: E402

REQUEST = dict(category="chair", steps=2, sdf_steps=2)


def test_seed_parsing_and_sharding():
    assert sample_shards.parse_seeds("0..3") == [0, 1, 2, 3]
    assert sample_shards.parse_seeds("5,1,9") == [5, 1, 9]
    for bad in ("3..1", "a..b", "1,1", "-1", "0..99999999"):
        with pytest.raises(ValueError):
            sample_shards.parse_seeds(bad)
    seeds = list(range(10))
    parts = [sample_shards.shard_seeds(seeds, i, 3) for i in range(3)]
    assert sorted(s for p in parts for s in p) == seeds and parts[1] == [1, 4, 7]


@pytest.fixture(scope="module")
def local_ray():
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        _node_ip_address="127.0.0.1",
        object_store_memory=80 * 1024 * 1024,
        log_to_driver=False,
        configure_logging=False,
    )
    yield
    ray.shutdown()


def test_shards_match_direct_calls(local_ray, tmp_path):
    records = sample_shards.run([0, 1], 2, str(tmp_path), REQUEST, timeout_s=600)
    assert [r["seed"] for r in records] == [0, 1]
    assert [r["shard"] for r in records] == ["0/2", "1/2"]
    lines = [json.loads(line) for line in (tmp_path / "manifest.jsonl").read_text().splitlines()]
    assert lines == records
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chair_0000_0.glb", "chair_0001_0.glb", "manifest.jsonl"]
    direct = las_vk.sample(seed=1, **REQUEST)[0]
    saved = trimesh.load(tmp_path / "chair_0001_0.glb", force="mesh", process=False)
    assert records[1]["triangles"] == len(direct.faces) > 100
    assert np.array_equal(np.asarray(saved.faces, np.uint32), direct.faces)
    assert np.array_equal(np.asarray(saved.vertices, np.float32), direct.vertices)
