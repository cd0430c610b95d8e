"""Sampling, meshes and their files, sketches, and two sessions at once."""

import io
import threading

import numpy as np
import pytest

import las_vk
from conftest import FAST, line_sketch, same_mesh


def test_module_sample_gives_a_mesh(chair):
    # The one-call API (own session, bundled models): the acceptance check.
    meshes = las_vk.sample(category="chair", steps=2, sdf_steps=2)
    assert len(meshes) == 1
    m = meshes[0]
    assert len(m.faces) > 100
    assert m.vertices.dtype == np.float32 and m.vertices.ndim == 2 and m.vertices.shape[1] == 3
    assert m.faces.dtype == np.uint32 and m.faces.shape[1] == 3
    assert m.normals.shape == m.vertices.shape and m.normals.dtype == np.float32
    assert m.faces.max() < len(m.vertices)
    assert np.isfinite(m.vertices).all()
    # Normalised to the unit sphere about the bounding-box centre.
    assert abs(np.linalg.norm(m.vertices - (m.vertices.min(0) + m.vertices.max(0)) / 2, axis=1).max() - 1) < 1e-4
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1, atol=1e-3)
    assert (m.category, m.seed, m.index, m.name) == ("chair", 0, 0, "chair_0000_0")
    assert m.cells > 0 and m.leaves > 0
    # Its own device and the shared (validated) session agree mesh for mesh.
    assert same_mesh(m, chair)


@pytest.mark.parametrize("ext", ["glb", "obj", "ply"])
def test_save_formats(chair, tmp_path, ext):
    trimesh = pytest.importorskip("trimesh")
    path = tmp_path / f"chair.{ext}"
    chair.save(path)
    loaded = trimesh.load(path, force="mesh", process=False)
    assert len(loaded.faces) == len(chair.faces)
    # glb / ply keep the vertices as they are; obj prints them as shortest round-trip text.
    assert np.allclose(np.asarray(loaded.vertices), chair.vertices, atol=1e-6)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left


def test_to_trimesh(chair):
    pytest.importorskip("trimesh")
    t = chair.to_trimesh()
    assert t.faces.shape == chair.faces.shape
    assert np.array_equal(np.asarray(t.vertices, np.float32), chair.vertices)


def test_sketch_from_numpy_equals_the_same_pixels_as_a_png(session, tmp_path):
    PIL = pytest.importorskip("PIL.Image")
    pixels = line_sketch()
    from_array = session.sample(sketch=pixels, view="front", seed=1, **FAST)
    assert len(from_array) == 1 and len(from_array[0].faces) > 100
    assert from_array[0].sketch == "array" and from_array[0].category is None
    path = tmp_path / "chair_sketch.png"
    PIL.fromarray(pixels).save(path)
    from_file = session.sample(sketch=str(path), view="front", seed=1, **FAST)
    # Pixels in memory are preprocessed exactly as the decoded PNG.
    assert same_mesh(from_array[0], from_file[0])
    assert from_file[0].name == "sketch_chair_sketch_0001_0"


def test_pil_and_numpy_sketches_are_the_same_input():
    from las_vk._sketch import prepare

    PIL = pytest.importorskip("PIL.Image")
    gray = line_sketch(100)
    rgb = np.stack([gray] * 3, axis=-1)
    assert prepare(PIL.fromarray(gray))[1] == prepare(gray)[1]
    assert prepare(PIL.fromarray(rgb))[1] == prepare(rgb)[1]
    rgba = np.concatenate([rgb, np.full((100, 100, 1), 255, np.uint8)], axis=-1)
    assert prepare(PIL.fromarray(rgba))[1][3] == 4
    # A palette image goes through RGB.
    assert prepare(PIL.fromarray(rgb).convert("P"))[1][3] == 3


def test_two_sessions_run_at_once(session, chair):
    # A second session beside the shared one, both generating at once in two threads (the
    # GIL is released during GPU work); each gives what one session alone makes.
    other = las_vk.Session(validation=True)
    results, errors = {}, []
    bar_output = io.StringIO()

    def run(name, s, **kw):
        try:
            results[name] = s.sample(category="chair", **FAST, **kw)[0]
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    progress = None
    try:
        progress = las_vk.tqdm_progress(file=bar_output)
    except ImportError:
        pass
    threads = [
        threading.Thread(target=run, args=("a", other), kwargs=dict(seed=0, progress=progress)),
        threading.Thread(target=run, args=("b", session), kwargs=dict(seed=5)),
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=600)
    assert not errors, errors
    assert same_mesh(results["a"], chair)
    assert not same_mesh(results["b"], chair)
    if progress is not None:
        assert "occupancy" in bar_output.getvalue() and "sdf" in bar_output.getvalue()
    other.close()
