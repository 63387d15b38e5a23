"""Hooks for tests and benchmarks: which compiled step a controller runs, and switching it off.

* :attr:`QPController.engine <qpik.controller.QPController.engine>` /
  :attr:`~qpik.controller.QPController.tasks_engine` and
  :attr:`DLSController.engine <qpik.controller.DLSController.engine>` name the compiled step in
  use (``"numpy"``: the general path);
* :func:`general_path` builds controllers without their compiled step, as
  ``QPIK_HOTPATH=0`` does for a whole process: the reference a compiled step is compared with.

A controller decides its path when it is built, so the switch acts on construction only.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from . import hotpath

__all__ = ["general_path"]


@contextmanager
def general_path(active: bool = True) -> Iterator[None]:
    """Controllers built inside the block take the general (numpy) path for every step
    (``active=False``: the default choice, a no-op block). Restores the previous setting."""
    before = hotpath.ENABLED
    hotpath.ENABLED = before and not active
    try:
        yield
    finally:
        hotpath.ENABLED = before
