"""Optional dependencies: import on first use, or raise an error naming the pip extra."""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import MissingDependencyError


def require(module: str, extra: str, purpose: str) -> ModuleType:
    """``import module``, or :class:`MissingDependencyError` naming ``qpik[extra]``.

    Parameters
    ----------
    module : str
        Module to import (``"matplotlib.pyplot"``).
    extra : str
        The pip extra of qpik that installs it (``"plots"``).
    purpose : str
        What needs it, for the message (``"qpik reproduce"``).
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        raise MissingDependencyError(
            f"{purpose} needs {top}, which is not installed; install it with "
            f"`pip install 'qpik[{extra}]'`"
        ) from exc
