"""las_vk: LAS-Diffusion 3D shape generation on any Vulkan GPU.

    import las_vk
    meshes = las_vk.sample(category="chair", seed=3)
    meshes[0].save("chair.glb")

`sample` loads the models for one call; a `Session` keeps the device, the models and the
sketch model's ViT loaded across calls. The GPU work runs with the GIL released; Ctrl-C (or a
progress callback returning False, or `Session.cancel()`) stops a generation after its
current step. Errors are `LasVkError` subclasses whose message is the CLI's one-line error.
"""

from __future__ import annotations

import os
import warnings
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

from . import _las_vk
from ._las_vk import (
    CATEGORIES,
    MAX_NUM,
    MAX_STEPS,
    Cancelled,
    DeviceError,
    InvalidArgument,
    LasVkError,
    ModelError,
)
from ._mesh import Mesh
from ._sketch import prepare as _prepare_sketch
from .progress import tqdm_progress

__all__ = [
    "CATEGORIES",
    "Cancelled",
    "DeviceError",
    "Generator",
    "InvalidArgument",
    "LasVkError",
    "Mesh",
    "ModelError",
    "Session",
    "convert",
    "devices",
    "sample",
    "tqdm_progress",
]

__version__ = "0.1.0"

PathLike = Union[str, "os.PathLike[str]"]
#: progress(stage, step, total): stage is "occupancy", "handoff", "sdf" or "mesh"; step 0
#: when a stage begins, then after each step. Return False to cancel; anything else goes on.
ProgressCallback = Callable[[str, int, int], Optional[bool]]
#: A view name ("left", "side-left", "front", "side-right", "right"), an index 0-4, "none"
#: (view-agnostic attention), or (azimuth, elevation) in degrees.
View = Union[str, int, Tuple[float, float]]

_U64 = 1 << 64


def _int(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        try:
            import numpy as np

            if isinstance(value, np.integer):
                value = int(value)
            else:
                raise TypeError
        except TypeError:
            raise InvalidArgument(f"{name} {value!r}: give an integer") from None
    if not lo <= value <= hi:
        raise InvalidArgument(f"{name} {value}: give {lo} to {hi}")
    return value


def _view(view: Optional[View]) -> Optional[str]:
    if view is None or isinstance(view, str):
        return view
    if isinstance(view, int) and not isinstance(view, bool):
        return str(view)
    if isinstance(view, (tuple, list)) and len(view) == 2:
        try:
            azimuth, elevation = float(view[0]), float(view[1])
        except (TypeError, ValueError):
            raise InvalidArgument(f"view {view!r}: (azimuth, elevation) must be numbers") from None
        return f"{azimuth!r},{elevation!r}"
    raise InvalidArgument(
        f"view {view!r}: give a name (left, side-left, front, side-right, right), 0-4, 'none' "
        "or (azimuth, elevation)"
    )


def _env_device(device: Optional[Union[int, str]]) -> Optional[str]:
    if device is None:
        return os.environ.get("LAS_VK_DEVICE") or None
    return str(device)


def _env_flag(name: str) -> bool:
    return os.environ.get(name, "").lower() in ("1", "true", "yes", "on")


def _default_cache() -> Optional[str]:
    base = os.environ.get("XDG_CACHE_HOME") or (
        os.path.join(os.environ["HOME"], ".cache") if os.environ.get("HOME") else None
    )
    return os.path.join(base, "las-vk", "pipelines.bin") if base else None


class Session:
    """A Vulkan device with models loaded once, for many `sample` calls.

    Args:
        models: None for the bundled models (the category model, and the sketch model for
            sketches, each loaded on first use), or two las-vk model files (occupancy and
            SDF, any order; `las_vk.convert` makes them from official checkpoints).
        vit: the ViT file a sketch model in `models` was trained with.
        device: a device index or a case-insensitive name substring (`las_vk.devices()`);
            default: $LAS_VK_DEVICE, else the best device.
        precision: "f32", or "f16" (convolution weights stored as 16-bit floats).
        validation: enable the Vulkan validation layer (default: $LAS_VK_VALIDATION); any
            message makes the call fail.

    Usable as a context manager (`with las_vk.Session() as s: ...`), which closes it.
    Sessions are independent: several may exist at once, in one thread or many; one session
    runs one generation at a time (a second call waits for the first).
    """

    def __init__(
        self,
        models: Optional[Sequence[PathLike]] = None,
        *,
        vit: Optional[PathLike] = None,
        device: Optional[Union[int, str]] = None,
        precision: str = "f32",
        validation: Optional[bool] = None,
    ) -> None:
        if isinstance(models, (str, os.PathLike)):
            raise InvalidArgument("models: give a list of two model files (occupancy and SDF), or None")
        self._native = _las_vk.Session(
            models=None if models is None else [os.fspath(m) for m in models],
            vit=None if vit is None else os.fspath(vit),
            device=_env_device(device),
            precision=precision,
            validation=_env_flag("LAS_VK_VALIDATION") if validation is None else bool(validation),
            pipeline_cache=_default_cache(),
        )

    @property
    def device(self) -> str:
        """The Vulkan device's name."""
        return self._native.device

    def sample(
        self,
        category: Optional[str] = None,
        sketch: Any = None,
        view: Optional[View] = None,
        num: int = 1,
        seed: int = 0,
        steps: int = 50,
        sdf_steps: int = 20,
        guidance: float = 1.0,
        ddim: bool = False,
        keep_all: bool = False,
        progress: Optional[ProgressCallback] = None,
        *,
        kernel_size: float = 4.0,
    ) -> List[Mesh]:
        """Generates `num` shapes in one batch; see `las_vk.sample` for the arguments."""
        num = _int("num", num, 1, MAX_NUM)
        seed = _int("seed", seed, 0, _U64 - 1)
        steps = _int("steps", steps, 1, MAX_STEPS)
        sdf_steps = _int("sdf_steps", sdf_steps, 1, MAX_STEPS)
        if category is not None and not isinstance(category, str):
            raise InvalidArgument(f"category {category!r}: give a name ({', '.join(CATEGORIES)})")
        if progress is not None and not callable(progress):
            raise InvalidArgument("progress: give a callable progress(stage, step, total)")
        try:
            guidance, kernel_size = float(guidance), float(kernel_size)
        except (TypeError, ValueError):
            raise InvalidArgument("guidance and kernel_size must be numbers") from None
        path, pixels, sketch_name = _prepare_sketch(sketch)
        native, notes = self._native.generate(
            category,
            path,
            pixels,
            _view(view),
            num,
            seed,
            steps,
            sdf_steps,
            guidance,
            bool(ddim),
            bool(keep_all),
            kernel_size,
            progress,
        )
        for note in notes:
            warnings.warn(note, stacklevel=2)
        return [
            Mesh._from_native(m, seed=seed, index=i, category=category, sketch=sketch_name)
            for i, m in enumerate(native)
        ]

    def cancel(self) -> None:
        """Stops the generation running now (call it from another thread) after its current
        step; that `sample` call raises `Cancelled`."""
        self._native.cancel()

    def close(self) -> None:
        """Frees the models and the device now (otherwise when the session is collected);
        raises LasVkError if validation messages are pending. Later calls raise LasVkError."""
        self._native.close()

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<las_vk.Session on {self.device}>"


#: Another name for `Session`.
Generator = Session


def sample(
    category: Optional[str] = None,
    sketch: Any = None,
    view: Optional[View] = None,
    num: int = 1,
    seed: int = 0,
    steps: int = 50,
    sdf_steps: int = 20,
    guidance: float = 1.0,
    ddim: bool = False,
    keep_all: bool = False,
    models: Optional[Sequence[PathLike]] = None,
    device: Optional[Union[int, str]] = None,
    progress: Optional[ProgressCallback] = None,
) -> List[Mesh]:
    """Generates shapes: occupancy diffusion, the GPU handoff, SDF diffusion, marching cubes.

    Args:
        category: "chair", "table", "car", "airplane" or "rifle" (text-conditioned models).
        sketch: a PNG/JPEG path, a uint8 numpy array (H, W), (H, W, 3) or (H, W, 4), or a PIL
            image, for sketch-conditioned models (with the bundled models: the bundled
            sketch model). Instead of `category`.
        view: the sketch's camera: "left", "side-left", "front", "side-right", "right", 0-4,
            "none" (view-agnostic), or (azimuth, elevation) in degrees. Needed with `sketch`.
        num: shapes in the batch (1-64); shape i of a batch differs from seed i's shape.
        seed: the noise seed (0 .. 2**64 - 1): the same seed and settings give the same mesh.
        steps, sdf_steps: DDPM steps of the occupancy and the SDF stage (1-1000; the
            official 50 and 20).
        guidance: classifier-free guidance weight (1: no unconditioned branch).
        ddim: DDIM instead of DDPM for the SDF stage.
        keep_all: keep every connected component (default: the largest).
        models: two model files (occupancy and SDF), or None for the bundled ones.
        device: a device index or name substring (default $LAS_VK_DEVICE, else the best).
        progress: progress(stage, step, total), called at each stage's start (step 0) and
            after every step; return False to cancel (raises `Cancelled`). An exception it
            raises (KeyboardInterrupt included) stops the run and propagates.

    Returns:
        `num` meshes (unit sphere, normals from the SDF gradient).

    Raises:
        InvalidArgument, ModelError, DeviceError, Cancelled (all LasVkError), and
        KeyboardInterrupt on Ctrl-C (after the GPU has stopped).
    """
    with Session(models, device=device) as session:
        return session.sample(
            category=category,
            sketch=sketch,
            view=view,
            num=num,
            seed=seed,
            steps=steps,
            sdf_steps=sdf_steps,
            guidance=guidance,
            ddim=ddim,
            keep_all=keep_all,
            progress=progress,
        )


def convert(ckpt: PathLike, out: PathLike, *, ema: bool = True, half: bool = False) -> str:
    """Converts an official LAS-Diffusion checkpoint (.ckpt) into a las-vk model file
    (`las-vk convert`); returns its stage, "occupancy" or "sdf". `ema=False` takes the raw
    training weights; `half=True` stores them as f16."""
    return _las_vk.convert(os.fspath(ckpt), os.fspath(out), ema=ema, half=half)


def devices() -> List[Dict[str, Any]]:
    """The Vulkan devices, as `las-vk devices` lists them: dicts with index, name, type,
    api_version, driver, chosen (the one a Session picks by default), unusable (why, or
    None), f16_texel_buffers and memory_bytes (device-local)."""
    return _las_vk.devices()
