"""Shared fixtures: one validated session and one small chair for the whole run (every
generation costs seconds on a CPU Vulkan driver, so the tests share them)."""

import numpy as np
import pytest

import las_vk

# 2 + 2 steps: the whole pipeline, quickly (the shapes are rough, but complete meshes).
FAST = dict(steps=2, sdf_steps=2)


@pytest.fixture(scope="session")
def session():
    s = las_vk.Session(validation=True)
    yield s
    s.close()


@pytest.fixture(scope="session")
def chair(session):
    return session.sample(category="chair", seed=0, **FAST)[0]


def line_sketch(size=224, thickness=3):
    """A chair-like line drawing (black strokes on white), as uint8 (H, W)."""
    img = np.full((size, size), 255, np.uint8)

    def line(x0, y0, x1, y1):
        n = max(abs(x1 - x0), abs(y1 - y0)) + 1
        for t in np.linspace(0.0, 1.0, n):
            x, y = round(x0 + t * (x1 - x0)), round(y0 + t * (y1 - y0))
            img[max(0, y - thickness // 2) : y + thickness - thickness // 2,
                max(0, x - thickness // 2) : x + thickness - thickness // 2] = 0

    s = size / 224
    for x0, y0, x1, y1 in [
        (70, 30, 150, 30), (70, 30, 70, 120), (150, 30, 150, 120),  # back
        (60, 120, 160, 120), (60, 140, 160, 140), (60, 120, 60, 140), (160, 120, 160, 140),  # seat
        (65, 140, 65, 200), (155, 140, 155, 200), (85, 140, 85, 185), (135, 140, 135, 185),  # legs
    ]:
        line(int(x0 * s), int(y0 * s), int(x1 * s), int(y1 * s))
    return img


def same_mesh(a, b):
    return (
        a.vertices.shape == b.vertices.shape
        and a.faces.shape == b.faces.shape
        and np.array_equal(a.vertices, b.vertices)
        and np.array_equal(a.faces, b.faces)
        and np.array_equal(a.normals, b.normals)
    )
