"""Progress bars for `las_vk.sample(progress=...)`."""

from __future__ import annotations

from typing import Any, Callable, Dict, Optional


def tqdm_progress(**tqdm_args: Any) -> Callable[[str, int, int], None]:
    """A progress callback showing one tqdm bar per stage (needs `pip install tqdm`):

        las_vk.sample(category="chair", progress=las_vk.tqdm_progress())

    Keyword arguments go to each `tqdm.tqdm` (e.g. `leave=False`, `file=sys.stdout`)."""
    from tqdm import tqdm

    bars: Dict[str, Any] = {}
    last: Optional[Any] = None

    def progress(stage: str, step: int, total: int) -> None:
        nonlocal last
        bar = bars.get(stage)
        if bar is None:
            if last is not None:
                last.close()
            bar = bars[stage] = tqdm(total=total, desc=stage, **tqdm_args)
            last = bar
        bar.update(step - bar.n)
        if step >= total and stage == "mesh":
            bar.close()

    return progress
