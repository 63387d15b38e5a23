"""A progress bar: ``tqdm`` when the ``qpik[experiments]`` extra is installed, else none."""

from __future__ import annotations

from typing import Any


class NoProgress:
    """The part of ``tqdm``'s interface the simulator uses, doing nothing."""

    def __enter__(self) -> NoProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def update(self, n: int = 1) -> None:
        """Ignore ``n`` steps."""

    def set_postfix_str(self, text: str) -> None:
        """Ignore ``text``."""

    def close(self) -> None:
        """Nothing to close."""


def progress_bar(**options: Any) -> Any:
    """``tqdm(**options)``, or a :class:`NoProgress` when tqdm is not installed."""
    try:
        from tqdm import tqdm
    except ImportError:
        return NoProgress()
    return tqdm(**options)
