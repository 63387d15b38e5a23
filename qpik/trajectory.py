r"""Task-space reference trajectories: position, velocity and acceleration at time ``t`` [SI].

Every trajectory answers :meth:`Trajectory.sample` with a :class:`TrajectorySample`
``(x, ẋ, ẍ)`` in metres, m/s and m/s². Three kinds:

* :class:`Ellipse` — the paper's closed path. With centre :math:`c`, semi-axes :math:`a, b`,
  orthonormal in-plane axes :math:`e_1, e_2`, period :math:`P` and start phase :math:`\theta_0`,

  .. math::

      x(t) = c + a\cos\theta\,e_1 + b\sin\theta\,e_2, \qquad
      \theta = \theta_0 + 2\pi t / P,

  with :math:`c` chosen so that :math:`x(0)` is the given start point.
* :class:`Segment` — a straight line from :math:`p_0` to :math:`p_1` with a minimum-jerk
  (quintic) timing :math:`x(t) = p_0 + (p_1 - p_0)\,s(t/T)`,
  :math:`s(u) = 10u^3 - 15u^4 + 6u^5`: rest to rest, zero acceleration at both ends, bounded
  jerk. Peaks: :math:`\max\dot s = 15/8`, :math:`\max|\ddot s| = 10/\sqrt3`,
  :math:`\max|\dddot s| = 60` (per :math:`T`, :math:`T^2`, :math:`T^3`).
* :class:`TimeWarp` — the same spatial path with its clock ramped in from rest:
  :math:`x_w(t) = x(\sigma(t))` with :math:`\dot\sigma(t) = h(t/T_r)`,
  :math:`h(u) = 3u^2 - 2u^3` for :math:`0 \le u \le 1` and :math:`\dot\sigma = 1` after, so
  :math:`\sigma(t) = T_r (u^3 - u^4/2)` during the ramp and :math:`\sigma = t - T_r/2` after it.
  Then :math:`\dot x_w = \dot x\,\dot\sigma` and :math:`\ddot x_w = \ddot x\,\dot\sigma^2 +
  \dot x\,\ddot\sigma`; velocity and acceleration start at zero (:math:`h(0) = h'(0) = 0`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ._validation import check_scalar, check_vector
from .errors import InvalidInputError

#: Peaks of the minimum-jerk profile s(u) = 10u³ − 15u⁴ + 6u⁵ and its derivatives in u.
MIN_JERK_PEAK_VELOCITY = 15.0 / 8.0
MIN_JERK_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)
MIN_JERK_PEAK_JERK = 60.0


@dataclass(frozen=True)
class TrajectorySample:
    """One sample of a task-space trajectory.

    Attributes
    ----------
    position : (3,) array
        ``x`` [m].
    velocity : (3,) array
        ``ẋ`` [m/s].
    acceleration : (3,) array
        ``ẍ`` [m/s²].
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class Trajectory(ABC):
    """A task-space reference: :meth:`sample` gives ``(x, ẋ, ẍ)`` at time ``t`` [s]."""

    @abstractmethod
    def sample(self, t: float) -> TrajectorySample:
        """Position [m], velocity [m/s] and acceleration [m/s²] at time ``t`` [s]."""

    def position(self, t: float) -> np.ndarray:
        """``x(t)`` (3,) [m]."""
        return self.sample(t).position

    def positions(self, times: np.ndarray) -> np.ndarray:
        """``x`` at each of ``times`` (k,), as a (k, 3) array [m]."""
        return np.array([self.position(float(t)) for t in np.asarray(times, dtype=float)])


def minimum_jerk(u: float) -> tuple[float, float, float]:
    """``(s, s', s'')`` of ``s(u) = 10u³ − 15u⁴ + 6u⁵`` at ``u`` clipped to ``[0, 1]``."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    u2 = u * u
    s = u2 * u * (10.0 - 15.0 * u + 6.0 * u2)
    ds = 30.0 * u2 * (1.0 - 2.0 * u + u2)
    dds = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2)
    return s, ds, dds


def minimum_jerk_duration(
    length: float, v_max: float, a_max: float, j_max: float | None = None
) -> float:
    r"""Shortest duration ``T`` [s] of a minimum-jerk move of ``length`` within the limits.

    .. math::

        T = \max\!\Big(\tfrac{15}{8}\tfrac{L}{v},\ \sqrt{\tfrac{10}{\sqrt3}\tfrac{L}{a}},\
        \sqrt[3]{60\,\tfrac{L}{j}}\Big)

    (units of ``length`` and of the limits must match: m, m/s, m/s², m/s³ or rad, rad/s, ...).
    """
    length = check_scalar("length", length, low=0.0)
    v_max = check_scalar("v_max", v_max, low=0.0, low_open=True)
    a_max = check_scalar("a_max", a_max, low=0.0, low_open=True)
    t = max(
        MIN_JERK_PEAK_VELOCITY * length / v_max,
        math.sqrt(MIN_JERK_PEAK_ACCELERATION * length / a_max),
    )
    if j_max is not None:
        j_max = check_scalar("j_max", j_max, low=0.0, low_open=True)
        t = max(t, (MIN_JERK_PEAK_JERK * length / j_max) ** (1.0 / 3.0))
    return t


class Segment(Trajectory):
    """Straight line ``p0 → p1`` [m] in ``duration`` [s], minimum-jerk timing (see module doc).

    Before ``t = 0`` it rests at ``p0``, after ``duration`` at ``p1``.
    """

    def __init__(self, p0: object, p1: object, duration: float) -> None:
        self.p0 = check_vector("p0", p0, 3)
        self.p1 = check_vector("p1", p1, 3)
        self.duration = check_scalar("duration", duration, low=0.0, low_open=True)
        self.delta = self.p1 - self.p0

    @property
    def length(self) -> float:
        """``‖p1 − p0‖`` [m]."""
        return float(np.linalg.norm(self.delta))

    def sample(self, t: float) -> TrajectorySample:
        T = self.duration
        s, ds, dds = minimum_jerk(t / T)
        return TrajectorySample(
            self.p0 + s * self.delta, (ds / T) * self.delta, (dds / (T * T)) * self.delta
        )

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Euclidean distance [m] of each point (k, 3) to the closed segment ``[p0, p1]``."""
        return segment_distance(points, self.p0, self.p1)


def segment_distance(points: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    r"""Distance [m] of points (k, 3) to the segment ``[p0, p1]``.

    :math:`d = \|p - p_0 - \mathrm{clip}(\lambda, 0, 1)(p_1 - p_0)\|` with
    :math:`\lambda = (p - p_0)\cdot(p_1 - p_0)/\|p_1 - p_0\|^2` (``λ = 0`` if ``p0 = p1``).
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    d = np.asarray(p1, dtype=float) - np.asarray(p0, dtype=float)
    rel = pts - p0
    dd = float(d @ d)
    lam = np.zeros(pts.shape[0]) if dd == 0.0 else np.clip(rel @ d / dd, 0.0, 1.0)
    return np.linalg.norm(rel - lam[:, None] * d, axis=1)


class Ellipse(Trajectory):
    """The paper's ellipse through ``start`` [m] (see module doc for the formula).

    Parameters
    ----------
    start : (3,) array
        ``x(0)`` [m].
    semi_axes : (2,) array
        ``(a, b)`` [m], both ``> 0``; ``a`` along ``major_axis``.
    major_axis, minor_axis : (3,) arrays
        In-plane directions ``e1, e2`` (normalised here; must be orthogonal). The motion goes
        from ``+e1`` towards ``+e2``, i.e. counter-clockwise about ``e1 × e2``.
    period : float
        ``P`` [s], ``> 0``.
    phase : float
        Start phase ``θ0`` [rad]; ``0`` starts at the end of the major axis.
    """

    def __init__(
        self,
        start: object,
        semi_axes: object,
        major_axis: object,
        minor_axis: object,
        period: float,
        phase: float = 0.0,
    ) -> None:
        self.start = check_vector("start", start, 3)
        axes = check_vector("semi_axes", semi_axes, 2)
        if np.any(axes <= 0.0):
            raise InvalidInputError(f"semi_axes must both be > 0 [m], got {axes}")
        self.a, self.b = float(axes[0]), float(axes[1])
        self.e1 = _unit("major_axis", major_axis)
        self.e2 = _unit("minor_axis", minor_axis)
        if abs(float(self.e1 @ self.e2)) > 1e-9:
            raise InvalidInputError(
                f"major_axis and minor_axis must be orthogonal, got cos = {self.e1 @ self.e2:.3g}"
            )
        self.period = check_scalar("period", period, low=0.0, low_open=True)
        self.phase = check_scalar("phase", phase)
        self.omega = 2.0 * math.pi / self.period  # [rad/s]
        c0, s0 = math.cos(self.phase), math.sin(self.phase)
        self.center = self.start - self.a * c0 * self.e1 - self.b * s0 * self.e2

    @property
    def normal(self) -> np.ndarray:
        """Unit normal ``e1 × e2`` of the plane."""
        return np.cross(self.e1, self.e2)

    def sample(self, t: float) -> TrajectorySample:
        th = self.phase + self.omega * t
        c, s = math.cos(th), math.sin(th)
        w = self.omega
        ac, bs = self.a * c, self.b * s
        pos = self.center + ac * self.e1 + bs * self.e2
        vel = w * (-self.a * s * self.e1 + self.b * c * self.e2)
        acc = -w * w * (ac * self.e1 + bs * self.e2)
        return TrajectorySample(pos, vel, acc)

    def peak_speed(self) -> float:
        """``ω max(a, b)`` [m/s]."""
        return self.omega * max(self.a, self.b)


def _unit(name: str, v: object) -> np.ndarray:
    arr = check_vector(name, v, 3)
    norm = float(np.linalg.norm(arr))
    if norm == 0.0:
        raise InvalidInputError(f"{name} must be a non-zero vector, got {arr}")
    return arr / norm


def ramp_clock(t: float, ramp_time: float) -> tuple[float, float, float]:
    """``(σ, σ̇, σ̈)`` of the smooth ramp-in clock of :class:`TimeWarp` at ``t`` [s]."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if ramp_time <= 0.0 or t >= ramp_time:
        return t - 0.5 * ramp_time, 1.0, 0.0
    u = t / ramp_time
    u2 = u * u
    return (
        ramp_time * (u2 * u - 0.5 * u2 * u2),
        3.0 * u2 - 2.0 * u2 * u,
        6.0 * u * (1 - u) / ramp_time,
    )


class TimeWarp(Trajectory):
    """``base`` with its clock ramped in from rest over ``ramp_time`` [s] (path unchanged).

    ``ramp_time = 0`` gives ``base`` itself. For ``t <= 0`` it rests at ``base(0)``.
    """

    def __init__(self, base: Trajectory, ramp_time: float) -> None:
        if not isinstance(base, Trajectory):
            raise InvalidInputError(f"base must be a Trajectory, got {type(base).__name__}")
        self.base = base
        self.ramp_time = check_scalar("ramp_time", ramp_time, low=0.0)

    def clock(self, t: float) -> tuple[float, float, float]:
        """``(σ, σ̇, σ̈)`` at ``t`` [s]."""
        return ramp_clock(t, self.ramp_time)

    def sample(self, t: float) -> TrajectorySample:
        sig, dsig, ddsig = self.clock(t)
        b = self.base.sample(sig)
        return TrajectorySample(
            b.position, b.velocity * dsig, b.acceleration * dsig * dsig + b.velocity * ddsig
        )
