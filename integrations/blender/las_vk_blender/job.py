"""A generation on a worker thread, polled from Blender's main thread (bpy is not
thread-safe: the worker only calls las_vk; objects are made by the poller)."""

from __future__ import annotations

import threading
import time
from typing import Any, Dict, List, Optional

_SESSION: Optional[Any] = None
_SESSION_LOCK = threading.Lock()


def session() -> Any:
    """One las_vk.Session for the add-on: the device and models stay loaded between clicks."""
    global _SESSION
    with _SESSION_LOCK:
        if _SESSION is None:
            import las_vk

            _SESSION = las_vk.Session()
        return _SESSION


def close_session() -> None:
    global _SESSION
    with _SESSION_LOCK:
        if _SESSION is not None:
            try:
                _SESSION.close()
            finally:
                _SESSION = None


# Progress weight of each stage (the SDF steps are the dearer ones per step).
_STAGES = {"occupancy": (0.0, 0.45), "handoff": (0.45, 0.05), "sdf": (0.5, 0.48), "mesh": (0.98, 0.02)}


class Job:
    """Runs `las_vk.Session.sample(**request)` on a thread.

    `poll()` (main thread) says whether it has ended; then `meshes` holds the result or
    `error` the one-line message; `cancelled` tells a cancel apart from a failure."""

    def __init__(self, request: Dict[str, Any]) -> None:
        self.request = request
        self.fraction = 0.0
        self.stage = "starting"
        self.meshes: List[Any] = []
        self.error: Optional[str] = None
        self.cancelled = False
        self.started = time.monotonic()
        self._cancel = threading.Event()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="las-vk generation", daemon=True)
        self._thread.start()

    def _progress(self, stage: str, step: int, total: int) -> bool:
        start, width = _STAGES.get(stage, (0.0, 0.0))
        self.fraction = start + width * (step / total if total else 1.0)
        self.stage = stage
        return not self._cancel.is_set()  # False cancels after the current step

    def _run(self) -> None:
        try:
            import las_vk

            try:
                self.meshes = session().sample(progress=self._progress, **self.request)
                self.fraction = 1.0
            except las_vk.Cancelled:
                self.cancelled = True
            except las_vk.LasVkError as e:
                self.error = str(e)
        except Exception as e:  # noqa: BLE001 - an import error or a bug: shown, not lost
            self.error = f"{type(e).__name__}: {e}"
        finally:
            self._done.set()

    def cancel(self) -> None:
        self._cancel.set()

    def poll(self) -> bool:
        """True once the worker has ended (its thread joined)."""
        if not self._done.is_set():
            return False
        self._thread.join()
        return True
