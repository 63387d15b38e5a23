"""Compiling the kernels, and running the same source as plain Python.

Every kernel of :mod:`qpik.compiled` and :mod:`qpik.compiled.dh_kernels` is written once and runs
three ways:

* **compiled** (numba, the ``qpik[fast]`` extra), on scalars: the hot path;
* **plain scalar**: the same functions as Python, every kernel name meaning its plain version
  (:func:`plain_namespace`), for the tests that compare the two runs;
* **plain array**: the element-wise kernels (box, braking, jerk stop) on whole joint vectors,
  with the three scalar primitives :func:`where`, :func:`minimum`, :func:`maximum` replaced by
  ``np.where``, ``np.minimum``, ``np.maximum``. :mod:`qpik.bounds` is this run.

Element-wise kernels therefore use only ``+ - * /``, comparisons, ``&``, ``|``, ``abs``,
``np.floor``/``np.ceil``/``np.sqrt``/``np.isfinite`` and the three primitives: no ``if`` on a
value, no ``min``/``max``, no ``and``/``or``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from types import FunctionType, ModuleType, SimpleNamespace
from typing import Any

import numpy as np

from . import dh_kernels

HAVE_NUMBA: bool = dh_kernels.HAVE_NUMBA
"""Whether the kernels are compiled (numba importable) or run as plain Python."""

jit = dh_kernels.jit

COMPILE_ERRORS: list[str] = []
"""Entry kernels that failed to compile here (an untested numba/LLVM): the hot path is off."""


def entry(signature: str) -> Callable[[Any], Any]:
    """``njit`` with an explicit signature for the kernels called from Python.

    An argument of another type (read-only, strided, another dtype) raises ``TypeError``
    instead of compiling a new specialisation in the middle of a control loop; the caller then
    takes the general path. Plain Python (``.py_func`` set) without numba, or if compiling fails
    (recorded in :data:`COMPILE_ERRORS`).
    """
    if not HAVE_NUMBA:
        return dh_kernels.plain_kernel
    import numba

    def decorate(fn: Any) -> Any:
        try:
            return numba.njit(signature, cache=True, error_model="numpy")(fn)
        except Exception as exc:  # the controllers must keep working on the general path
            COMPILE_ERRORS.append(f"{fn.__name__}: {type(exc).__name__}: {exc}")
            return dh_kernels.plain_kernel(fn)

    return decorate


def lazy_entries(
    module: str, entries: dict[str, tuple[str, Callable[..., Any]]]
) -> Callable[[str], Any]:
    """A module ``__getattr__`` compiling the entry kernels ``entries`` on first reference.

    ``entries[name] = (signature, fn)``: ``module.name`` is ``entry(signature)(fn)``, compiled
    (or loaded from numba's cache) when the name is first read and then stored in the module, so
    importing the module compiles nothing and a controller compiles only the entries it uses.
    Kernels called from other kernels must call ``fn``'s ``@jit`` body, not the entry.
    """
    import sys

    def __getattr__(name: str) -> Any:
        if name not in entries:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        signature, fn = entries[name]
        kernel = entry(signature)(fn)
        setattr(sys.modules[module], name, kernel)
        return kernel

    return __getattr__


@jit()
def where(cond, a, b):
    """``a if cond else b`` (``np.where`` in the array run)."""
    return a if cond else b


@jit()
def minimum(a, b):
    """``min(a, b)`` (``np.minimum`` in the array run)."""
    return a if a <= b else b


@jit()
def maximum(a, b):
    """``max(a, b)`` (``np.maximum`` in the array run)."""
    return a if a >= b else b


@jit()
def clip(x, lo, hi):
    """``minimum(maximum(x, lo), hi)``: ``np.clip`` in either run."""
    return minimum(maximum(x, lo), hi)


ARRAY_PRIMITIVES: dict[str, Any] = {"where": np.where, "minimum": np.minimum, "maximum": np.maximum}
"""What the scalar primitives mean in the array run."""


def plain_namespace(
    modules: Iterable[ModuleType], overrides: dict[str, Any] | None = None
) -> SimpleNamespace:
    """Every kernel of ``modules`` as plain Python, all the way down.

    ``kernel.py_func`` un-jits only the top level: the kernels it calls are still numba
    dispatchers. Here each function is rebuilt from its code over one namespace (the modules'
    globals merged) in which every kernel name means its plain version, or ``overrides[name]``.
    """
    namespace: dict[str, Any] = {}
    kernels: dict[str, Any] = {}
    for module in modules:
        glob = vars(module)
        namespace.update(glob)
        kernels.update({k: v.py_func for k, v in glob.items() if hasattr(v, "py_func")})
        # the entries not compiled yet (lazy_entries): their Python functions
        lazy = glob.get("LAZY_ENTRIES", {})
        kernels.update({k: fn for k, (_sig, fn) in lazy.items() if k not in kernels})
    for name, fn in kernels.items():
        namespace[name] = FunctionType(fn.__code__, namespace, name, fn.__defaults__)
    namespace.update(overrides or {})
    return SimpleNamespace(**{name: namespace[name] for name in kernels})
