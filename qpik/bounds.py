r"""The per-step joint-velocity box, never empty (DESIGN.md §5).

For joint ``i`` with state ``(q, v_prev)`` and limits ``q_min, q_max, v_max, a_max`` (optionally
``j_max`` with the previous acceleration ``a_prev``), the next command ``v`` held over ``dt``
must satisfy, by decreasing precedence:

1. **acceleration** ``v_prev − a_max dt ≤ v ≤ v_prev + a_max dt`` (physical);
2. **velocity** ``|v| ≤ v_max``;
3. **position with braking (viability)**: after the step, ``q + v dt``, the joint must still be
   able to stop inside ``[q_min, q_max]`` decelerating by ``a_max dt`` per step. The exact
   distance covered from velocity ``v ≥ 0`` — one step at ``v``, then steps at
   ``v − a_max dt``, ``v − 2 a_max dt`` … down to zero — is

   .. math::

       D(v) = dt\,\big(v\,(m+1) - a\,dt\,\tfrac{m(m+1)}{2}\big),\quad m = \lfloor v/(a\,dt)\rfloor,

   continuous, piecewise linear and increasing. The bound is ``v ≤ D⁻¹(q_max − q)`` (and
   ``v ≥ −D⁻¹(q − q_min)``), with the closed-form inverse
   ``m = ⌊(√(1 + 8 s/(a dt²)) − 1)/2⌋``, ``D⁻¹(s) = (s/dt + a dt m(m+1)/2)/(m+1)``.
   If ``v_k`` satisfies it, ``v_{k+1} = v_k − a dt`` satisfies it at the next state (``D``
   shifts by exactly ``v_k dt``) and lies in the acceleration box: the bounds are recursively
   feasible, with no overshoot beyond rounding. The continuous-time form ``v² ≤ 2 a (q_max −
   q_next)`` underestimates the sampled braking distance and overshoots by ``O(a dt²)``.
4. **jerk** (optional, best effort): ``a_prev − j_max dt ≤ (v − v_prev)/dt ≤ a_prev + j_max dt``.

Intersection rule (never empty): each lower-precedence interval is clipped endpoint-wise into the
higher-precedence one; clipping an ordered pair into an interval keeps it ordered, so the box is
never empty. Consequences: a joint faster than ``v_max`` gets the point ``v_prev ∓ a_max dt``
(brake as hard as allowed); a joint outside ``[q_min, q_max]`` gets the single velocity that
returns fastest — toward the limit, at most ``v_max``, braking-safe for the opposite limit —
clipped into the acceleration box; where the jerk interval misses the box, the box endpoint
nearest to it is used (jerk is then exceeded, and :attr:`JointBox.jerk_relaxed` says so).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .robots.limits import JointLimits


class BoundSource(IntEnum):
    """Which limit defines an edge of the box."""

    ACCELERATION = 0
    VELOCITY = 1
    POSITION = 2
    JERK = 3


@dataclass(frozen=True)
class JointBox:
    """Joint-velocity box ``lo ≤ v ≤ hi`` [rad/s] for one control step.

    Attributes
    ----------
    lo, hi : (n,) arrays
        Box edges [rad/s], ``lo <= hi`` always.
    lo_source, hi_source : (n,) int arrays
        :class:`BoundSource` of each edge.
    jerk_relaxed : (n,) bool array
        Joints where the jerk interval did not meet the box (best-effort jerk).
    """

    lo: np.ndarray
    hi: np.ndarray
    lo_source: np.ndarray
    hi_source: np.ndarray
    jerk_relaxed: np.ndarray

    def contains(self, v: np.ndarray, tol: float = 0.0) -> bool:
        """True if ``lo - tol <= v <= hi + tol`` elementwise."""
        return bool(np.all(v >= self.lo - tol) and np.all(v <= self.hi + tol))

    def clip(self, v: np.ndarray) -> np.ndarray:
        """``v`` clipped into the box."""
        return np.minimum(np.maximum(v, self.lo), self.hi)

    @classmethod
    def unbounded(cls, n: int) -> JointBox:
        """A box with infinite edges (used by the unconstrained closed-form controller)."""
        src = np.full(n, BoundSource.VELOCITY, dtype=np.int8)
        return cls(np.full(n, -np.inf), np.full(n, np.inf), src, src, np.zeros(n, dtype=bool))


def braking_distance(v: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Exact sampled braking distance ``D(v)`` [rad] from speed ``v >= 0`` (see module doc)."""
    v = np.asarray(v, dtype=float)
    step = a_max * dt
    m = np.floor(v / step)
    return dt * (v * (m + 1.0) - step * m * (m + 1.0) / 2.0)


def braking_velocity(s: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Largest ``v >= 0`` with ``D(v) <= s`` for ``s >= 0`` [rad]: the inverse of ``D``."""
    s = np.maximum(np.asarray(s, dtype=float), 0.0)
    step = a_max * dt
    with np.errstate(invalid="ignore", over="ignore"):
        m = np.floor((np.sqrt(1.0 + 8.0 * s / (step * dt)) - 1.0) / 2.0)
        v = (s / dt + step * m * (m + 1.0) / 2.0) / (m + 1.0)
    return np.where(np.isfinite(s), v, np.inf)


def joint_box(
    q: np.ndarray,
    v_prev: np.ndarray,
    dt: float,
    limits: JointLimits,
    a_prev: np.ndarray | None = None,
    use_jerk: bool = False,
) -> JointBox:
    """The never-empty joint-velocity box for the next step (see module docstring).

    Parameters
    ----------
    q : (n,) array
        Joint position the command will integrate from [rad].
    v_prev : (n,) array
        Previous command [rad/s].
    dt : float
        Control period [s].
    limits : JointLimits
        Position [rad], velocity [rad/s], acceleration [rad/s²], jerk [rad/s³] limits.
    a_prev : (n,) array, optional
        Previous acceleration [rad/s²], needed for the jerk bound (zero if omitted).
    use_jerk : bool
        Apply ``limits.j_max`` (ignored when the limits have no jerk).

    Returns
    -------
    JointBox
        Never empty: ``lo <= hi`` for every joint.
    """
    n = q.shape[0]
    acc_lo = v_prev - limits.a_max * dt
    acc_hi = v_prev + limits.a_max * dt
    vmax = limits.v_max

    # Position bounds with exact sampled braking; a joint outside its range gets the fastest
    # braking-safe return velocity (a point), which the clipping below makes reachable.
    up = braking_velocity(limits.q_max - q, limits.a_max, dt)
    down = braking_velocity(q - limits.q_min, limits.a_max, dt)
    above = q > limits.q_max
    below = q < limits.q_min
    pos_hi = np.where(above, -np.minimum(down, vmax), up)
    pos_lo = np.where(below, np.minimum(up, vmax), -down)
    pos_hi = np.where(below, pos_lo, pos_hi)
    pos_lo = np.where(above, pos_hi, pos_lo)

    # velocity clipped into acceleration
    vel_lo = np.clip(-vmax, acc_lo, acc_hi)
    vel_hi = np.clip(vmax, acc_lo, acc_hi)
    lo_src = np.where(vel_lo > acc_lo, BoundSource.VELOCITY, BoundSource.ACCELERATION)
    hi_src = np.where(vel_hi < acc_hi, BoundSource.VELOCITY, BoundSource.ACCELERATION)

    # position clipped into (velocity ∩ acceleration)
    lo = np.clip(pos_lo, vel_lo, vel_hi)
    hi = np.clip(pos_hi, vel_lo, vel_hi)
    lo_src = np.where(lo > vel_lo, BoundSource.POSITION, lo_src)
    hi_src = np.where(hi < vel_hi, BoundSource.POSITION, hi_src)

    relaxed = np.zeros(n, dtype=bool)
    if use_jerk and limits.j_max is not None:
        a0 = np.zeros(n) if a_prev is None else a_prev
        jerk_lo = v_prev + (a0 - limits.j_max * dt) * dt
        jerk_hi = v_prev + (a0 + limits.j_max * dt) * dt
        relaxed = (jerk_hi < lo) | (jerk_lo > hi)
        new_lo = np.clip(jerk_lo, lo, hi)
        new_hi = np.clip(jerk_hi, lo, hi)
        lo_src = np.where(new_lo > lo, BoundSource.JERK, lo_src)
        hi_src = np.where(new_hi < hi, BoundSource.JERK, hi_src)
        lo, hi = new_lo, new_hi
    return JointBox(lo, hi, lo_src.astype(np.int8), hi_src.astype(np.int8), relaxed)
