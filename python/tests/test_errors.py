"""Bad arguments fail at once with a one-line InvalidArgument naming the argument; model
and device problems have their own classes; cancellation stops a run cleanly."""

import os
import signal
import threading

import numpy as np
import pytest

import las_vk
from conftest import FAST, same_mesh


def test_hierarchy():
    for cls in (las_vk.InvalidArgument, las_vk.ModelError, las_vk.DeviceError, las_vk.Cancelled):
        assert issubclass(cls, las_vk.LasVkError) and issubclass(cls, Exception)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(category="sofa"), ["unknown category `sofa`", "chair"]),
        (dict(category="chair", num=0), ["num 0", "1 to 64"]),
        (dict(category="chair", num=65), ["num 65"]),
        (dict(category="chair", steps=0), ["steps 0"]),
        (dict(category="chair", sdf_steps=1001), ["sdf_steps 1001", "1 to 1000"]),
        (dict(category="chair", seed=-1), ["seed -1"]),
        (dict(category="chair", seed=1.5), ["seed 1.5", "integer"]),
        (dict(category="chair", guidance=float("nan")), ["guidance NaN"]),
        (dict(category="chair", guidance=-1), ["guidance -1"]),
        (dict(category=3), ["category 3"]),
        (dict(category="chair", view="front"), ["view needs a sketch"]),
        (dict(), ["text-conditioned", "category"]),
        (dict(category="chair", sketch=np.zeros((8, 8), np.uint8), view="front"), ["not both"]),
        (dict(sketch=np.zeros((8, 8), np.uint8)), ["view"]),
        (dict(sketch=np.zeros((8, 8), np.uint8), view="sideways"), ["unknown sketch view `sideways`"]),
        (dict(sketch=np.zeros((8, 8), np.uint8), view=7), ["view index 7"]),
        (dict(sketch=np.zeros((8, 8), np.uint8), view=(10, 95)), ["elevation 95"]),
        (dict(sketch=np.zeros((8, 8), np.float32), view="front"), ["dtype float32", "uint8"]),
        (dict(sketch=np.zeros((8, 8, 2), np.uint8), view="front"), ["shape (8, 8, 2)"]),
        (dict(sketch=np.zeros((0, 8), np.uint8), view="front"), ["empty"]),
        (dict(sketch=[[0]], view="front"), ["a list", "numpy"]),
        (dict(sketch="/nonexistent/sketch.png", view="front"), ["/nonexistent/sketch.png"]),
        (dict(category="chair", progress=5), ["progress"]),
    ],
)
def test_bad_arguments(session, kwargs, words):
    with pytest.raises(las_vk.InvalidArgument) as e:
        session.sample(**{**FAST, **kwargs})
    message = str(e.value)
    assert "\n" not in message
    for w in words:
        assert w in message, message


def test_model_and_device_errors(tmp_path):
    with pytest.raises(las_vk.InvalidArgument, match="two"):
        las_vk.Session(models=[tmp_path / "a.safetensors"])
    with pytest.raises(las_vk.ModelError, match="missing.safetensors"):
        las_vk.Session(models=[tmp_path / "missing.safetensors", tmp_path / "b.safetensors"])
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a model")
    with pytest.raises(las_vk.ModelError, match="junk.safetensors"):
        las_vk.sample(category="chair", models=[junk, junk], **FAST)
    with pytest.raises(las_vk.DeviceError, match="no-such-gpu"):
        las_vk.Session(device="no-such-gpu")
    with pytest.raises(las_vk.InvalidArgument, match="precision"):
        las_vk.Session(precision="f8")
    with pytest.raises(las_vk.ModelError, match="nothing.ckpt"):
        las_vk.convert(tmp_path / "nothing.ckpt", tmp_path / "out.safetensors")
    assert not (tmp_path / "out.safetensors").exists()


def test_bad_mesh_files(chair, tmp_path):
    with pytest.raises(las_vk.InvalidArgument, match=r"unknown mesh format `\.stl`"):
        chair.save(tmp_path / "chair.stl")
    with pytest.raises(OSError, match="no-such-dir"):
        chair.save(tmp_path / "no-such-dir" / "chair.glb")
    broken = las_vk.Mesh(chair.vertices, chair.faces + len(chair.vertices), chair.normals)
    with pytest.raises(las_vk.InvalidArgument, match="out of range"):
        broken.save(tmp_path / "broken.glb")
    assert list(tmp_path.iterdir()) == []


def test_closed_session():
    s = las_vk.Session()
    s.close()
    s.close()  # twice is fine
    with pytest.raises(las_vk.LasVkError, match="closed"):
        s.sample(category="chair", **FAST)


def _stages(events):
    return [(stage, step) for stage, step, _ in events]


def test_cancel_from_the_callback_then_generate_again(session, chair):
    events = []

    def progress(stage, step, total):
        events.append((stage, step, total))
        return not (stage == "occupancy" and step == 1)  # False: cancel

    with pytest.raises(las_vk.Cancelled):
        session.sample(category="chair", progress=progress, steps=50, sdf_steps=2)
    assert _stages(events) == [("occupancy", 0), ("occupancy", 1)]
    # The session is intact: the same request as the shared chair gives the same mesh.
    assert same_mesh(session.sample(category="chair", seed=0, **FAST)[0], chair)


def test_keyboard_interrupt_in_the_callback_propagates(session):
    events = []

    def progress(stage, step, total):
        events.append((stage, step, total))
        if stage == "sdf":
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        session.sample(category="chair", progress=progress, **FAST)
    assert _stages(events)[-1] == ("sdf", 0)


def test_ctrl_c_stops_a_run(session):
    # SIGINT arrives from another thread while the GPU works with the GIL released; the
    # hook after the current step sees it and the run ends with KeyboardInterrupt.
    events = []

    def progress(stage, step, total):
        events.append((stage, step, total))
        if step == 0 and stage == "occupancy":
            threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT)).start()

    # Python's own handler, also where SIGINT was inherited ignored (a background job).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            session.sample(category="chair", progress=progress, steps=50, sdf_steps=2)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert all(stage == "occupancy" for stage, _ in _stages(events))
    assert len(events) <= 3


def test_session_cancel_from_another_thread(session):
    started = threading.Event()

    def progress(stage, step, total):
        if stage == "occupancy" and step == 1:
            started.set()

    canceller = threading.Thread(target=lambda: started.wait(120) and session.cancel())
    canceller.start()
    with pytest.raises(las_vk.Cancelled):
        session.sample(category="chair", progress=progress, steps=50, sdf_steps=2)
    canceller.join()
