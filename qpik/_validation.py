"""Input validators shared by the whole package.

Each validator raises :class:`~qpik.errors.InvalidInputError` naming the argument, the offending
value and what is valid, and returns a clean ``float64`` array (or ``float``).

What counts as a real number: Python ``int`` and ``float``, numpy integer and floating scalars,
and arrays (or nested lists/tuples) of them. Rejected, never converted: ``bool`` (``True`` is not
1 s), strings (``"0.001"``), complex numbers (no silent loss of the imaginary part), ``None``
and object arrays. Every message is one line.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidInputError

_F64 = np.dtype(np.float64)
_abs = np.abs
_math_isfinite = math.isfinite
#: dtype kinds accepted as real numbers: signed/unsigned integers and floats
_REAL_KINDS = frozenset("iuf")
_KIND_NAMES = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes"}


def short_repr(x: object) -> str:
    """A one-line, at most 200-character rendering of ``x`` for error messages."""
    if isinstance(x, np.ndarray):
        text = np.array2string(x, precision=4, threshold=12, separator=", ")
    elif isinstance(x, (np.integer, np.floating)):
        text = repr(x.item())  # 9.0, not np.float64(9.0)
    else:
        text = repr(x)
    text = " ".join(text.split())
    return text if len(text) < 200 else text[:197] + "..."


def _has_bool(x: object) -> bool:
    """True if ``x`` is a bool or a (nested) list/tuple holding one."""
    if isinstance(x, (bool, np.bool_)):
        return True
    if isinstance(x, (list, tuple)):
        return any(_has_bool(e) for e in x)
    return False


def as_real_array(name: str, x: object, what: str = "a numeric array") -> np.ndarray:
    """``x`` as a ``float64`` array of real numbers (any shape), or raise naming ``name``.

    Integers are accepted and converted; booleans, strings, complex numbers, ``None`` and object
    arrays are rejected (see module docstring). A ``float64`` array is returned as is (no copy).
    """
    if isinstance(x, np.ndarray) and x.dtype == np.float64:
        return x
    if isinstance(x, (str, bytes)) or _has_bool(x):
        raise InvalidInputError(
            f"{name} must be {what} (not a bool or a string), got {short_repr(x)}"
        )
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as exc:  # ragged nesting
        raise InvalidInputError(f"{name} must be {what}, got {short_repr(x)}") from exc
    if raw.dtype.kind not in _REAL_KINDS:
        kind = _KIND_NAMES.get(raw.dtype.kind, f"{raw.dtype} values")
        raise InvalidInputError(
            f"{name} must be {what} of real numbers, got {kind}: {short_repr(x)}"
        )
    return raw.astype(np.float64, copy=False)


#: the smallest subnormal: ``|x| · TINY < 1e-15`` for every finite float64 ``x``
TINY = 5e-324
#: constant vectors of :data:`TINY`, by length (the few lengths a controller sees)
_TINY_VECTORS: dict[int, np.ndarray] = {}


def _tiny(size: int) -> np.ndarray:
    t = _TINY_VECTORS.get(size)
    if t is None:
        t = _TINY_VECTORS.setdefault(size, np.full(size, TINY))
    return t


def all_finite(x: np.ndarray) -> bool:
    """Whether every entry of the float array ``x`` (any shape) is finite.

    One dot product decides: ``|x| · t`` with ``t`` a vector of the smallest subnormal
    (:data:`TINY`). Each term is non-negative and, for a finite entry, below 1e-15 (it
    underflows, never overflows), so the sum is finite exactly when every entry is: a NaN or an
    inf entry propagates, and with no negative term there is no ``inf − inf``. Exact, about
    twice as fast as ``np.isfinite(x).all()`` on a short vector, and no floating-point warning
    for any input (underflow is ignored by numpy's default error state).
    """
    r = x if x.ndim == 1 else x.reshape(-1)
    return _math_isfinite(_abs(r).dot(_tiny(r.shape[0])))


def both_finite(x: np.ndarray, y: np.ndarray) -> bool:
    """Whether every entry of the float arrays ``x`` and ``y`` is finite (:func:`all_finite`
    of each)."""
    return all_finite(x) and all_finite(y)


def check_vector(
    name: str, x: object, size: int | None = None, *, finite: bool = True
) -> np.ndarray:
    """Return ``x`` as a 1-D float array of length ``size``, or raise naming ``name``.

    A float64 array of the right shape is returned as is after one finiteness test (the
    per-cycle cost of a control loop's inputs: no copy, no conversion; the test is
    :func:`all_finite`'s, inlined).
    """
    if x.__class__ is np.ndarray and x.dtype is _F64 and x.ndim == 1:
        if (size is None or x.shape[0] == size) and (
            not finite or _math_isfinite(_abs(x).dot(_tiny(x.shape[0])))
        ):
            return x
    arr = as_real_array(name, x)
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        want = f"shape ({size},)" if size is not None else "a 1-D array"
        raise InvalidInputError(f"{name} must have {want}, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite (no NaN or inf), got {short_repr(arr)}")
    return arr


def check_matrix(name: str, x: object, shape: tuple[int | None, int | None]) -> np.ndarray:
    """Return ``x`` as a finite 2-D float array of ``shape`` (``None`` = any), or raise."""
    arr = as_real_array(name, x, "a numeric matrix")
    ok = arr.ndim == 2 and all(s is None or s == a for s, a in zip(shape, arr.shape, strict=False))
    if not ok:
        raise InvalidInputError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InvalidInputError(
            f"{name} must be finite (no NaN or inf); entry [{bad[0]}, {bad[1]}] is "
            f"{float(arr[tuple(bad)])!r}: {short_repr(arr)}"
        )
    return arr


def check_real_scalar(name: str, x: object) -> float:
    """``x`` as a Python float if it is a real number (int or float, not bool), else raise."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        if isinstance(x, np.ndarray) and x.ndim == 0 and x.dtype.kind in _REAL_KINDS:
            return float(x)
        raise InvalidInputError(
            f"{name} must be a number (not a bool or a string), got {short_repr(x)}"
        )
    return float(x)


def check_scalar(
    name: str,
    x: object,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
) -> float:
    """Return ``x`` as a finite float in ``[low, high]`` (``(low, high]`` if ``low_open``)."""
    val = check_real_scalar(name, x)
    bad_low = val <= low if low_open else val < low
    if not math.isfinite(val) or bad_low or val > high:
        lb = "(" if low_open else "["
        raise InvalidInputError(f"{name} must be finite and in {lb}{low}, {high}], got {val!r}")
    return val


def frozen_copy(x: object) -> np.ndarray:
    """A read-only view of a private float copy of ``x``: its owner (a task, a limit) keeps it
    as a field, a caller's later change to its own array does not reach it, and the owner's
    setters write new values into the copy in place (:func:`overwrite`), which the view shows."""
    view = np.array(x, dtype=float).view()
    view.flags.writeable = False
    return view


def overwrite(owner: object, field: str, value: np.ndarray) -> None:
    """Set ``owner.field`` to the checked ``value``: written into the copy behind the field's
    read-only view (:func:`frozen_copy`) when the shapes match, no allocation; otherwise (another
    shape, ``None`` before, an unpickled or deep-copied owner) a new :func:`frozen_copy`. Works
    on frozen dataclasses."""
    current = getattr(owner, field)
    base = None if current is None else current.base
    if base.__class__ is np.ndarray and base.flags.writeable and base.shape == value.shape:
        base[...] = value
    else:
        object.__setattr__(owner, field, frozen_copy(value))
