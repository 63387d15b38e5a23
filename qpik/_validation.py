"""Input validators shared by the whole package.

Each validator raises :class:`~qpik.errors.InvalidInputError` naming the argument, the offending
value and what is valid, and returns a clean ``float64`` array.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidInputError


def _short(x: object) -> str:
    text = (
        np.array2string(np.asarray(x), precision=4, threshold=12) if _is_arraylike(x) else repr(x)
    )
    return text if len(text) < 200 else text[:197] + "..."


def _is_arraylike(x: object) -> bool:
    return isinstance(x, (np.ndarray, list, tuple))


def check_vector(
    name: str, x: object, size: int | None = None, *, finite: bool = True
) -> np.ndarray:
    """Return ``x`` as a 1-D float array of length ``size``, or raise naming ``name``."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a numeric array, got {_short(x)}") from exc
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        want = f"shape ({size},)" if size is not None else "a 1-D array"
        raise InvalidInputError(f"{name} must have {want}, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite (no NaN or inf), got {_short(arr)}")
    return arr


def check_matrix(name: str, x: object, shape: tuple[int | None, int | None]) -> np.ndarray:
    """Return ``x`` as a finite 2-D float array of ``shape`` (``None`` = any), or raise."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a numeric matrix, got {_short(x)}") from exc
    ok = arr.ndim == 2 and all(s is None or s == a for s, a in zip(shape, arr.shape, strict=False))
    if not ok:
        raise InvalidInputError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite (no NaN or inf), got {_short(arr)}")
    return arr


def check_scalar(
    name: str,
    x: object,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
) -> float:
    """Return ``x`` as a finite float in ``[low, high]`` (``(low, high]`` if ``low_open``)."""
    try:
        val = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a number, got {_short(x)}") from exc
    bad_low = val <= low if low_open else val < low
    if not math.isfinite(val) or bad_low or val > high:
        lb = "(" if low_open else "["
        raise InvalidInputError(f"{name} must be finite and in {lb}{low}, {high}], got {val!r}")
    return val
