"""Optional dependencies: import on first use, or raise an error naming the pip extra."""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import TYPE_CHECKING, TypeGuard

from .errors import MissingDependencyError

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation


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


def is_scipy_rotation(obj: object) -> TypeGuard[Rotation]:
    """Whether ``obj`` is a ``scipy.spatial.transform.Rotation``, without importing scipy's
    spatial package (a ``Rotation`` can only exist once the user has imported it)."""
    import sys

    mod = sys.modules.get("scipy.spatial.transform")
    return mod is not None and isinstance(obj, mod.Rotation)
