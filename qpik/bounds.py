r"""The per-step joint-velocity box, never empty (docs/design.md §5).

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
4. **jerk** (optional): ``a_prev − j_max dt ≤ (v − v_prev)/dt ≤ a_prev + j_max dt``, made
   recursively feasible by two jerk-aware viability bounds (``a = (v − v_prev)/dt``,
   ``c = j_max dt`` the largest change of ``a`` per step):

   * velocity: the acceleration must be able to ramp down to 0 at ``j_max`` before ``|v|``
     passes ``v_max``. Ramping from ``a > 0`` adds ``dt (a + (a − c) + (a − 2c) + …)`` to
     ``v_prev``, the same sum as the sampled braking distance with ``(v, a_max) → (a, j_max)``:
     ``D_j(a) ≤ v_max − v_prev``, i.e. ``v ≤ v_prev + dt D_j⁻¹(v_max − v_prev)``
     (:func:`braking_velocity` with ``j_max``), and symmetrically from below. Along the
     ramp the condition holds again at the next step (``D_j`` shifts by exactly ``a dt``).
   * position: after the step the joint must be able to stop before the limit with the
     *jerk-limited* stop: ``a_m = max(a − m c, −a_max)``, ``v_m = v_{m−1} + a_m dt``, distance
     ``E(v) = dt Σ_m max(v_m, 0)`` (:func:`jerk_stop_distance`, closed form); the bound is
     ``q + E(v) ≤ q_max``, the largest such ``v`` found by bisection (only for joints where
     it can bind), and symmetrically for ``q_min``. The stop from the next state is the rest of
     the same stop, so this bound too holds again along it.

   From a state at rest inside the limits the whole box is then non-empty at every step with
   the jerk interval inside it (no relaxation), provided the stop's own tail fits: the
   velocity swing of ramping ``a`` from ``−a_max`` back to 0, ``D_j(a_max)`` (about
   ``a_max²/(2 j_max)``), is below ``v_max``, and the range ``q_max − q_min`` exceeds the
   stop's backward drift. The published limits of the built-in arms satisfy both by orders
   of magnitude; otherwise (and from states outside the limits) the jerk is best effort.

Intersection rule (never empty): each lower-precedence interval is clipped endpoint-wise into the
higher-precedence one; clipping an ordered pair into an interval keeps it ordered, so the box is
never empty. Consequences: a joint faster than ``v_max`` gets the point ``v_prev ∓ a_max dt``
(brake as hard as allowed); a joint outside ``[q_min, q_max]`` gets the single velocity that
returns fastest — toward the limit, at most ``v_max``, braking-safe for the opposite limit —
clipped into the acceleration box; where the jerk interval misses the box, the box endpoint
nearest to it is used (jerk is then exceeded, and :attr:`JointBox.jerk_relaxed` says so). The
jerk-aware viability bounds rank with the position bound (below acceleration and velocity,
above the jerk interval).

The formulas are written once, in :mod:`qpik.compiled.box`; this module runs them on whole joint
vectors (numpy), the compiled hot path on scalars. The two runs agree bit for bit.

:class:`JointBoxLimit` (exported as :class:`qpik.limits.JointBoxLimit`) is the box as the
controllers hold it: the limits, ``dt`` and the jerk setting. It is not a row limit: the
controller always applies it, as the QP's box bounds, and its fallback stays inside it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from ._validation import check_scalar
from .compiled import box as _box
from .errors import InvalidInputError
from .robots.limits import JointLimits

#: a joint is outside its range only beyond ``OUTSIDE_SLACK · max(1, |q|)`` [rad] (rounding)
OUTSIDE_SLACK = _box.OUTSIDE_SLACK


class BoundSource(IntEnum):
    """Which limit defines an edge of the box."""

    ACCELERATION = int(_box.SRC_ACC)
    VELOCITY = int(_box.SRC_VEL)
    POSITION = int(_box.SRC_POS)
    JERK = int(_box.SRC_JERK)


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
    return _box.array_run().braking_distance(np.asarray(v, dtype=float), a_max, dt)


def braking_velocity(s: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Largest ``v >= 0`` with ``D(v) <= s`` for ``s >= 0`` [rad]: the inverse of ``D``."""
    with np.errstate(invalid="ignore", over="ignore"):
        return _box.array_run().braking_velocity(np.asarray(s, dtype=float), a_max, dt)


def jerk_stop_distance(
    v: np.ndarray, a: np.ndarray, a_max: np.ndarray, j_max: np.ndarray, dt: float
) -> np.ndarray:
    r"""Distance [rad] covered in the ``+`` direction by the jerk-limited sampled stop.

    One step at ``v`` [rad/s] (reached with acceleration ``a`` [rad/s²]), then
    ``a_m = max(a − m c, −a_max)``, ``c = j_max dt``, ``v_m = v_{m−1} + a_m dt``:
    :math:`E = dt \sum_{m \ge 0} \max(v_m, 0)`. During the ramp (``m ≤ P``,
    ``P = ⌈(a + a_max)/c⌉ − 1`` steps with ``a_m > −a_max``)
    :math:`v_m = v + dt\,(a m − c\,m(m+1)/2)`, a concave quadratic in ``m`` whose positive
    part is summed in closed form between its roots; after it the stop continues at
    ``−a_max``: the sampled braking distance :func:`braking_distance` of ``v_P``.
    """
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        return _box.array_run().jerk_stop_distance(
            np.asarray(v, dtype=float), np.asarray(a, dtype=float), a_max, j_max, dt
        )


def jerk_bound_on(use_jerk: bool | None, limits: JointLimits, a_prev: object | None) -> bool:
    """Whether the box bounds the jerk: never without ``limits.j_max``; with it, as
    ``use_jerk`` says, and by default (``use_jerk`` None) whenever the step gets the previous
    acceleration ``a_prev`` (the jerk bound needs it; a step without it has no jerk state)."""
    if limits.j_max is None:
        return False
    if use_jerk is None:
        return a_prev is not None
    return bool(use_jerk)


def joint_box(
    q: np.ndarray,
    v_prev: np.ndarray,
    dt: float,
    limits: JointLimits,
    a_prev: np.ndarray | None = None,
    use_jerk: bool | None = False,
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
    use_jerk : bool or None
        Apply ``limits.j_max`` (ignored when the limits have no jerk); None: when ``a_prev`` is
        given (:func:`jerk_bound_on`).

    Returns
    -------
    JointBox
        Never empty: ``lo <= hi`` for every joint.
    """
    jerk = jerk_bound_on(use_jerk, limits, a_prev)
    n = q.shape[0]
    a0 = np.zeros(n) if a_prev is None else a_prev
    j_max = limits.j_max if jerk else np.full(n, np.inf)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        lo, hi, lo_src, hi_src, relaxed = _box.array_run().joint_bounds(
            q, v_prev, a0, limits.q_min, limits.q_max, limits.v_max, limits.a_max, j_max, dt, jerk
        )
    return JointBox(lo, hi, lo_src.astype(np.int8), hi_src.astype(np.int8), relaxed)


@dataclass(frozen=True, eq=False)
class JointBoxLimit:
    """The never-empty joint-velocity box of each step.

    Parameters
    ----------
    limits : JointLimits
        Position [rad], velocity [rad/s], acceleration [rad/s²], jerk [rad/s³] limits.
    dt : float
        Control period [s].
    use_jerk : bool or None
        Apply ``limits.j_max`` (ignored when the limits have none); None: when the step gets
        ``a_prev`` (:func:`qpik.bounds.jerk_bound_on`).
    """

    limits: JointLimits
    dt: float
    use_jerk: bool | None = False

    def __post_init__(self) -> None:
        if not isinstance(self.limits, JointLimits):
            raise InvalidInputError(
                f"JointBoxLimit.limits must be a JointLimits, got {type(self.limits).__name__}"
            )
        object.__setattr__(
            self, "dt", check_scalar("JointBoxLimit.dt", self.dt, low=0.0, low_open=True)
        )

    def box(self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None = None) -> JointBox:
        """The box for the step from ``q`` (n,) [rad] after the command ``v_prev`` (n,) [rad/s]
        (``a_prev`` (n,) [rad/s²] the previous acceleration, for the jerk bound)."""
        return joint_box(q, v_prev, self.dt, self.limits, a_prev, self.use_jerk)
