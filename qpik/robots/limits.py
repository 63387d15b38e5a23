"""Joint limits of a serial chain: position, velocity, acceleration and optional jerk.

Every limit is bounded to a physically meaningful range (:data:`RANGES`), wide enough for any
arm and narrow enough that the joint box of :mod:`qpik.bounds` (products such as
``a_max dt²`` and ``j_max dt³``, quotients such as ``v_max² / a_max``) stays finite and
normal in float64 at every control period ``dt`` in :data:`qpik.config.DT_RANGE`:

* ``q_min``, ``q_max``: ``[-1e3, 1e3]`` rad, or ``q_min = -inf`` with ``q_max = +inf`` for a
  continuous joint (no position limit; one infinite side alone is rejected);
* ``v_max``: ``[1e-6, 1e6]`` rad/s;
* ``a_max``: ``[1e-4, 1e9]`` rad/s²;
* ``j_max`` (optional): ``[1e-2, 1e12]`` rad/s³.

The upper ends are far above any arm so that a test or a study can make a limit inactive.

The arrays are read-only: a changed limit is a new :class:`JointLimits`
(:meth:`JointLimits.with_overrides`, ``robot.with_limits``), so that every consumer (the
general controller path and the compiled one alike) sees the limits it was built with.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .._validation import as_real_array, short_repr
from ..errors import InvalidInputError, LimitsError

Q_ABS_MAX = 1e3  # [rad], largest finite |q_min|, |q_max|
#: ``name -> (low, high, unit)``: the closed range every finite entry of a rate limit must be in
RANGES: dict[str, tuple[float, float, str]] = {
    "v_max": (1e-6, 1e6, "rad/s"),
    "a_max": (1e-4, 1e9, "rad/s²"),
    "j_max": (1e-2, 1e12, "rad/s³"),
}
_Q_VALID = {
    "q_min": f"in [{-Q_ABS_MAX:g}, {Q_ABS_MAX:g}] rad, or -inf (with q_max = +inf) for a "
    "continuous joint",
    "q_max": f"in [{-Q_ABS_MAX:g}, {Q_ABS_MAX:g}] rad, or +inf (with q_min = -inf) for a "
    "continuous joint",
}


def valid_range(name: str) -> str:
    """What ``name`` (a limit field) may be, as written in the error messages."""
    if name in _Q_VALID:
        return _Q_VALID[name]
    low, high, unit = RANGES[name]
    return f"finite and > 0, in [{low:g}, {high:g}] {unit}"


def limit_array(name: str, value: object, n: int | None = None) -> np.ndarray:
    """``value`` as a new 1-D float array of ``n`` entries (a scalar is broadcast), checked
    against the range of the limit ``name`` (joint by joint; ``q_min <= q_max`` is checked by
    :class:`JointLimits`).

    Raises
    ------
    LimitsError
        Naming the limit, the first offending joint, its value and the valid range.
    """
    try:
        arr = as_real_array(name, value, "numeric: a number or a list of numbers")
    except InvalidInputError as exc:
        raise LimitsError(f"{exc} (valid: {valid_range(name)})") from None
    if arr.ndim == 0:
        arr = np.full(1 if n is None else n, float(arr))
    if arr.ndim != 1 or (n is not None and arr.shape != (n,)):
        want = f"shape ({n},)" if n is not None else "one dimension"
        raise LimitsError(f"{name} must be a scalar or have {want}, got shape {arr.shape}")
    if np.any(np.isnan(arr)):
        raise LimitsError(f"{name} must not contain NaN (valid: {valid_range(name)}), got {arr}")
    if name in _Q_VALID:
        unlimited = -np.inf if name == "q_min" else np.inf
        bad = np.flatnonzero((np.abs(arr) > Q_ABS_MAX) & (arr != unlimited))
    else:
        low, high, _ = RANGES[name]
        bad = np.flatnonzero(~np.isfinite(arr) | (arr < low) | (arr > high))
    if bad.size:
        i = int(bad[0])
        raise LimitsError(
            f"{name} must be {valid_range(name)} for every joint; joint {i}: "
            f"{name}={float(arr[i])!r}"
        )
    out = np.array(arr, dtype=np.float64)  # a copy the caller cannot write through
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, all in SI units, validated and read-only (module docstring).

    Attributes
    ----------
    q_min, q_max : (n,) arrays
        Position limits [rad], ``q_min <= q_max``, ``|q| <= 1e3`` or, for a continuous joint,
        ``q_min = -inf`` and ``q_max = +inf``.
    v_max : (n,) array
        Velocity limit [rad/s], ``|q̇| <= v_max``, in ``[1e-6, 1e6]``.
    a_max : (n,) array
        Acceleration limit [rad/s²], ``|q̈| <= a_max``, in ``[1e-4, 1e9]``.
    j_max : (n,) array or None
        Optional jerk limit [rad/s³], in ``[1e-2, 1e12]``.

    Raises
    ------
    LimitsError
        At construction, naming the limit, the joint, the value and the valid range.
    """

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        n = None
        for name in ("q_min", "q_max", "v_max", "a_max", "j_max"):
            value = getattr(self, name)
            if value is None and name == "j_max":
                continue
            arr = limit_array(name, value, n)
            n = arr.shape[0]
            object.__setattr__(self, name, arr)
        lo, hi = self.q_min, self.q_max
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            i = int(bad[0])
            raise LimitsError(
                f"q_min must be <= q_max for every joint; joint {i}: q_min={float(lo[i])!r} > "
                f"q_max={float(hi[i])!r} [rad]"
            )
        bad = np.flatnonzero(np.isinf(lo) != np.isinf(hi))
        if bad.size:
            i = int(bad[0])
            raise LimitsError(
                "q_min and q_max must be both finite, or -inf and +inf (a continuous joint), for "
                f"every joint; joint {i}: q_min={float(lo[i])!r}, q_max={float(hi[i])!r} [rad]"
            )

    @classmethod
    def create(
        cls,
        n: int,
        q_min: object,
        q_max: object,
        v_max: object,
        a_max: object,
        j_max: object | None = None,
    ) -> JointLimits:
        """Validate and broadcast limits for ``n`` joints (scalars apply to every joint)."""
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InvalidInputError(f"n must be a positive integer, got {short_repr(n)}")
        n = int(n)
        return cls(
            limit_array("q_min", q_min, n),
            limit_array("q_max", q_max, n),
            limit_array("v_max", v_max, n),
            limit_array("a_max", a_max, n),
            None if j_max is None else limit_array("j_max", j_max, n),
        )

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.q_min.shape[0])

    def with_overrides(self, **kwargs: object) -> JointLimits:
        """Return new, validated limits with some fields replaced (``None`` values are ignored)."""
        fields: dict[str, object] = {
            "q_min": self.q_min,
            "q_max": self.q_max,
            "v_max": self.v_max,
            "a_max": self.a_max,
            "j_max": self.j_max,
        }
        fields.update({k: v for k, v in kwargs.items() if v is not None})
        return JointLimits.create(self.n, **fields)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, JointLimits):
            return NotImplemented
        same_j = (self.j_max is None and other.j_max is None) or (
            self.j_max is not None
            and other.j_max is not None
            and np.array_equal(self.j_max, other.j_max)
        )
        return same_j and all(
            np.array_equal(getattr(self, f), getattr(other, f))
            for f in ("q_min", "q_max", "v_max", "a_max")
        )

    if not TYPE_CHECKING:  # unhashable (mutable arrays); mypy reads no None for __hash__
        __hash__ = None
