"""Joint limits of a serial chain: position, velocity, acceleration and optional jerk."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInputError, LimitsError

#: what each limit may be, for the error messages
_VALID = {
    "q_min": "a number or ±inf [rad]",
    "q_max": "a number or ±inf [rad]",
    "v_max": "finite and > 0 [rad/s]",
    "a_max": "finite and > 0 [rad/s²]",
    "j_max": "finite and > 0 [rad/s³]",
}


def _as_limit(name: str, value: object, n: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise LimitsError(f"{name} must be numeric, got {value!r}") from exc
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise LimitsError(f"{name} must be a scalar or have shape ({n},), got shape {arr.shape}")
    if np.any(np.isnan(arr)):
        raise LimitsError(f"{name} must not contain NaN (valid: {_VALID[name]}), got {arr}")
    return arr.copy()


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, all in SI units.

    Attributes
    ----------
    q_min, q_max : (n,) arrays
        Position limits [rad]. ``q_min <= q_max``; ``±inf`` means unlimited.
    v_max : (n,) array
        Velocity limit [rad/s], ``|q̇| <= v_max``, finite and ``> 0``.
    a_max : (n,) array
        Acceleration limit [rad/s²], ``|q̈| <= a_max``, finite and ``> 0``.
    j_max : (n,) array or None
        Optional jerk limit [rad/s³], finite and ``> 0``.
    """

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray | None = field(default=None)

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
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise InvalidInputError(f"n must be a positive integer, got {n!r}")
        lo = _as_limit("q_min", q_min, n)
        hi = _as_limit("q_max", q_max, n)
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            i = int(bad[0])
            raise LimitsError(
                f"q_min must be <= q_max for every joint; joint {i}: q_min={float(lo[i])!r} > "
                f"q_max={float(hi[i])!r} [rad]"
            )
        arrays = {"v_max": v_max, "a_max": a_max}
        if j_max is not None:
            arrays["j_max"] = j_max
        checked = {}
        for name, value in arrays.items():
            arr = _as_limit(name, value, n)
            bad = np.flatnonzero(~np.isfinite(arr) | (arr <= 0.0))
            if bad.size:
                i = int(bad[0])
                raise LimitsError(
                    f"{name} must be finite and > 0 for every joint; joint {i}: "
                    f"{name}={float(arr[i])!r}"
                )
            checked[name] = arr
        return cls(lo, hi, checked["v_max"], checked["a_max"], checked.get("j_max"))

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.q_min.shape[0])

    def with_overrides(self, **kwargs: object) -> JointLimits:
        """Return new, validated limits with some fields replaced (``None`` values are ignored)."""
        fields = {
            "q_min": self.q_min,
            "q_max": self.q_max,
            "v_max": self.v_max,
            "a_max": self.a_max,
            "j_max": self.j_max,
        }
        fields.update({k: v for k, v in kwargs.items() if v is not None})
        return JointLimits.create(self.n, **fields)  # type: ignore[arg-type]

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

    __hash__ = None  # type: ignore[assignment]
