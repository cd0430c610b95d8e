"""Type stubs of the native module (python/src); the public API is `las_vk`."""

from typing import Any, Dict, List, Optional, Sequence, Tuple

CATEGORIES: List[str]
MAX_NUM: int
MAX_STEPS: int

class LasVkError(Exception): ...
class InvalidArgument(LasVkError): ...
class ModelError(LasVkError): ...
class DeviceError(LasVkError): ...
class Cancelled(LasVkError): ...

#: (vertices, normals, faces, cells, leaves): little-endian f32 / f32 / u32 bytes.
_MeshBytes = Tuple[bytes, bytes, bytes, int, int]

class Session:
    def __init__(
        self,
        models: Optional[Sequence[str]] = None,
        vit: Optional[str] = None,
        device: Optional[str] = None,
        precision: str = "f32",
        validation: bool = False,
        pipeline_cache: Optional[str] = None,
    ) -> None: ...
    @property
    def device(self) -> str: ...
    def cancel(self) -> None: ...
    def close(self) -> None: ...
    def generate(
        self,
        category: Optional[str],
        sketch_path: Optional[str],
        sketch_pixels: Optional[Tuple[bytes, int, int, int]],
        view: Optional[str],
        num: int,
        seed: int,
        steps: int,
        sdf_steps: int,
        guidance: float,
        ddim: bool,
        keep_all: bool,
        kernel_size: float,
        progress: Optional[Any],
    ) -> Tuple[List[_MeshBytes], List[str]]: ...

def devices(validation: bool = False) -> List[Dict[str, Any]]: ...
def convert(checkpoint: str, output: str, ema: bool = True, half: bool = False) -> str: ...
def write_mesh(vertices: bytes, normals: bytes, faces: bytes, path: str) -> None: ...
