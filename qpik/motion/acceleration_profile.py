r"""The bang-bang time law of :func:`~qpik.motion.timing.time_optimal` and its moving average.

:class:`AccelerationProfile` is ``s(t)`` with piecewise-constant ``s̈``, built from the phase-plane
solution (:mod:`qpik.motion.phase_plane`); :func:`smoothed` is its moving average of width ``w``
[s], ``s̃(t) = (1/w) ∫_{t−w}^{t} s(τ) dτ``, whose ``s̃⃛(t) = (s̈(t) − s̈(t − w))/w`` is bounded
(the jerk smoothing, described in :mod:`qpik.motion.timing`).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInputError


@dataclass(frozen=True)
class AccelerationProfile:
    """Piecewise-constant ``s̈`` in time: knots ``t, s, ṡ, ∫s`` and ``s̈`` per interval.

    Before ``t = 0`` the path moves at ``ṡ_0`` (``s̈ = 0``); after the last knot it rests at
    ``s_N``. ``P(t) = ∫_0^t s`` is kept for the moving average of the jerk smoothing.
    """

    t: np.ndarray
    s: np.ndarray
    v: np.ndarray
    u: np.ndarray
    p: np.ndarray
    lists: tuple[list[float], ...] = field(init=False, repr=False)  # the same, for :meth:`at`

    def __post_init__(self) -> None:
        arrays = (self.t, self.s, self.v, self.u, self.p)
        object.__setattr__(self, "lists", tuple(x.tolist() for x in arrays))

    @classmethod
    def from_grid(cls, s: np.ndarray, x: np.ndarray, u: np.ndarray) -> AccelerationProfile:
        v = np.sqrt(x)
        with np.errstate(divide="ignore"):
            dt = 2.0 * np.diff(s) / (v[:-1] + v[1:])
        if not np.all(np.isfinite(dt)):
            raise InvalidInputError(
                "path: the timing stalls (zero speed inside the path); the limits leave no "
                "motion along it"
            )
        t = np.concatenate([[0.0], np.cumsum(dt)])
        dp = s[:-1] * dt + v[:-1] * dt**2 / 2.0 + u * dt**3 / 6.0
        return cls(t, s, v, u, np.concatenate([[0.0], np.cumsum(dp)]))

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def at(self, t: float) -> tuple[float, float, float, float]:
        """:meth:`evaluate` at one time, in plain floats (the per-cycle path)."""
        knots, ss, vs, us, ps = self.lists
        if t < 0.0:
            return ss[0] + vs[0] * t, vs[0], 0.0, t * (ss[0] + vs[0] * t / 2.0)
        if t > knots[-1]:
            return ss[-1], 0.0, 0.0, ps[-1] + ss[-1] * (t - knots[-1])
        i = min(bisect.bisect_right(knots, t) - 1, len(us) - 1)
        tau, si, vi, ui = t - knots[i], ss[i], vs[i], us[i]
        s = si + tau * (vi + tau * ui / 2.0)
        return s, vi + tau * ui, ui, ps[i] + tau * (si + tau * (vi / 2.0 + tau * ui / 6.0))

    def smoothed_at(self, t: float, width: float) -> tuple[float, float, float, float]:
        """:func:`smoothed` at one time, in plain floats."""
        now = self.at(t)
        if width == 0.0:
            return now[0], max(now[1], 0.0), now[2], 0.0
        ago = self.at(t - width)
        s = min(max((now[3] - ago[3]) / width, 0.0), self.lists[1][-1])
        v = max((now[0] - ago[0]) / width, 0.0)
        return s, v, (now[1] - ago[1]) / width, (now[2] - ago[2]) / width

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(s, ṡ, s̈, P)`` at the times ``t`` (any shape) [m, m/s, m/s², m·s]."""
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.u.shape[0] - 1)
        tau = t - self.t[i]
        si, vi, ui = self.s[i], self.v[i], self.u[i]
        s = si + tau * (vi + tau * ui / 2.0)
        v = vi + tau * ui
        a = ui + 0.0 * tau
        p = self.p[i] + tau * (si + tau * (vi / 2.0 + tau * ui / 6.0))
        before, after = t < 0.0, t > self.t[-1]
        s0, v0, s_end, tail = self.s[0], self.v[0], self.s[-1], t - self.t[-1]
        s = np.where(before, s0 + v0 * t, np.where(after, s_end, s))
        v = np.where(before, v0, np.where(after, 0.0, v))
        a = np.where(before | after, 0.0, a)
        p = np.where(before, t * (s0 + v0 * t / 2.0), np.where(after, self.p[-1] + s_end * tail, p))
        return s, v, a, p


def smoothed(prof: AccelerationProfile, width: float, t: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(s, ṡ, s̈, s⃛)`` of ``prof`` averaged over ``[t − width, t]`` (the jerk smoothing of
    :mod:`qpik.motion.timing`), ``t`` of any shape."""
    if width == 0.0:
        s, v, a, _ = prof.evaluate(t)
        return s, np.maximum(v, 0.0), a, np.zeros_like(s)  # ṡ ≥ 0 also after rounding
    now, ago = prof.evaluate(t), prof.evaluate(t - width)
    s, v, a, j = ((now[k] - ago[k]) / width for k in (3, 0, 1, 2))
    return np.clip(s, 0.0, prof.s[-1]), np.maximum(v, 0.0), a, j
