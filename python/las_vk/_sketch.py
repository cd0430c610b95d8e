"""Sketch inputs: a file path, a numpy array or a PIL image, made into what the native
module takes (a path, or packed 8-bit pixels with their channel count)."""

from __future__ import annotations

import os
from typing import Any, Optional, Tuple

import numpy as np

from ._las_vk import InvalidArgument

#: (path, pixels, name): pixels are (bytes, width, height, channels).
Prepared = Tuple[Optional[str], Optional[Tuple[bytes, int, int, int]], Optional[str]]

# Bound on a sketch's pixels (it is resized to 224 x 224): 64 megapixels.
MAX_PIXELS = 1 << 26


def _pixels(a: np.ndarray, what: str) -> Tuple[bytes, int, int, int]:
    if a.dtype != np.uint8:
        raise InvalidArgument(f"{what}: dtype {a.dtype}; give uint8 pixels (0-255)")
    if a.ndim == 2:
        channels = 1
    elif a.ndim == 3 and a.shape[2] in (1, 3, 4):
        channels = a.shape[2]
    else:
        raise InvalidArgument(f"{what}: shape {a.shape}; give (H, W), (H, W, 3) RGB or (H, W, 4) RGBA")
    h, w = a.shape[0], a.shape[1]
    if h == 0 or w == 0:
        raise InvalidArgument(f"{what}: the image is empty ({w} x {h})")
    if h * w > MAX_PIXELS:
        raise InvalidArgument(f"{what}: {w} x {h} pixels is over the {MAX_PIXELS} pixel limit")
    return np.ascontiguousarray(a).tobytes(), w, h, channels


def prepare(sketch: Any) -> Prepared:
    """Path -> (path, None, stem); array -> (None, pixels, "array"); PIL -> (None, pixels, "image")."""
    if sketch is None:
        return None, None, None
    if isinstance(sketch, (str, os.PathLike)):
        path = os.fspath(sketch)
        return path, None, os.path.splitext(os.path.basename(path))[0]
    if isinstance(sketch, np.ndarray):
        return None, _pixels(sketch, "sketch array"), "array"
    # A PIL image, without importing PIL unless one is given.
    if hasattr(sketch, "mode") and hasattr(sketch, "convert") and hasattr(sketch, "size"):
        mode = sketch.mode
        if mode not in ("L", "RGB", "RGBA"):
            # Palette, gray+alpha, 16-bit ...: through RGBA (alpha composited onto white, as
            # the file loader does), else RGB.
            has_alpha = mode in ("LA", "PA", "La") or (mode == "P" and "transparency" in sketch.info)
            sketch = sketch.convert("RGBA" if has_alpha else "RGB")
        return None, _pixels(np.asarray(sketch), "sketch image"), "image"
    raise InvalidArgument(
        f"sketch: a {type(sketch).__name__}; give a file path, a uint8 numpy array or a PIL image"
    )
