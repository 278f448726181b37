"""A progress bar on a terminal (tqdm), silent elsewhere."""

from __future__ import annotations

from typing import Any

from tqdm import tqdm


class Progress:
    """Context manager counting records; a no-op when disabled."""

    def __init__(self, total: int, enabled: bool, desc: str = "") -> None:
        self._bar = tqdm(total=total, desc=desc, unit="msg", dynamic_ncols=True, mininterval=0.2) if enabled else None

    def update(self, _record: Any = None) -> None:
        if self._bar is not None:
            self._bar.update()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.close()
