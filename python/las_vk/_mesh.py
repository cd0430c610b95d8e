"""The mesh type that `las_vk.sample` returns."""

from __future__ import annotations

import os
from typing import Any, Optional, Union

import numpy as np

from . import _las_vk


class Mesh:
    """One generated shape: an indexed triangle mesh with per-vertex normals.

    Attributes:
        vertices: (n, 3) float32 positions (centred and scaled to the unit sphere).
        faces: (m, 3) uint32 vertex indices, counter-clockwise seen from outside.
        normals: (n, 3) float32 unit normals (from the SDF gradient).
        seed: the seed of the call that made it.
        index: its position in that call's batch (0 .. num - 1).
        category: the category it was conditioned on, or None.
        sketch: the sketch's name (file stem, or "array" / "image"), or None.
        cells: occupied 64^3 cells after the first stage.
        leaves: 128^3 leaves the SDF stage denoised.
    """

    __slots__ = ("vertices", "faces", "normals", "seed", "index", "category", "sketch", "cells", "leaves")

    def __init__(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        normals: Optional[np.ndarray] = None,
        *,
        seed: int = 0,
        index: int = 0,
        category: Optional[str] = None,
        sketch: Optional[str] = None,
        cells: int = 0,
        leaves: int = 0,
    ) -> None:
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float32).reshape(-1, 3)
        self.faces = np.ascontiguousarray(faces, dtype=np.uint32).reshape(-1, 3)
        if normals is None:
            normals = np.zeros_like(self.vertices)
        self.normals = np.ascontiguousarray(normals, dtype=np.float32).reshape(-1, 3)
        self.seed, self.index, self.category, self.sketch = seed, index, category, sketch
        self.cells, self.leaves = cells, leaves

    @classmethod
    def _from_native(cls, native: tuple, **meta: Any) -> "Mesh":
        v, n, f, cells, leaves = native
        return cls(
            np.frombuffer(v, dtype="<f4").reshape(-1, 3).copy(),
            np.frombuffer(f, dtype="<u4").reshape(-1, 3).copy(),
            np.frombuffer(n, dtype="<f4").reshape(-1, 3).copy(),
            cells=cells,
            leaves=leaves,
            **meta,
        )

    @property
    def name(self) -> str:
        """`<category or sketch_name>_<seed:04>_<index>`, as `las-vk sample` names its files."""
        stem = self.category or (f"sketch_{self.sketch}" if self.sketch else "shape")
        return f"{stem}_{self.seed:04d}_{self.index}"

    def save(self, path: Union[str, "os.PathLike[str]"]) -> None:
        """Writes the mesh as .glb, .obj or .ply (by the extension), with the CLI's writers;
        through a temporary file, so a failure leaves no partial file."""
        _las_vk.write_mesh(
            self.vertices.astype("<f4").tobytes(),
            self.normals.astype("<f4").tobytes(),
            self.faces.astype("<u4").tobytes(),
            os.fspath(path),
        )

    def to_trimesh(self) -> Any:
        """The mesh as a `trimesh.Trimesh` (needs `pip install trimesh`)."""
        try:
            import trimesh
        except ImportError as e:
            raise ImportError("Mesh.to_trimesh() needs trimesh: pip install trimesh") from e
        return trimesh.Trimesh(
            vertices=self.vertices, faces=self.faces, vertex_normals=self.normals, process=False
        )

    def __len__(self) -> int:
        return len(self.faces)

    def __repr__(self) -> str:
        return f"<las_vk.Mesh {self.name}: {len(self.vertices)} vertices, {len(self.faces)} faces>"
