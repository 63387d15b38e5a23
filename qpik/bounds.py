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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .robots.limits import JointLimits

#: a joint is outside its range only beyond ``OUTSIDE_SLACK · max(1, |q|)`` [rad] (rounding)
OUTSIDE_SLACK = 16.0 * float(np.finfo(float).eps)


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
    c = j_max * dt
    p = np.maximum(np.ceil((a + a_max) / c) - 1.0, 0.0)
    # v_m = α + β m + γ m², positive between the roots r1 < r2
    alpha, beta, gamma = v, dt * (a - 0.5 * c), -0.5 * dt * c
    disc = beta * beta - 4.0 * alpha * gamma
    root = np.sqrt(np.maximum(disc, 0.0))
    r1 = (-beta + root) / (2.0 * gamma)  # γ < 0: this is the smaller root
    r2 = (-beta - root) / (2.0 * gamma)
    m_lo = np.maximum(np.floor(r1) + 1.0, 0.0)
    m_hi = np.minimum(np.ceil(r2) - 1.0, p)
    count = np.maximum(m_hi - m_lo + 1.0, 0.0)
    s1_m = _sum_powers(m_lo, m_hi, 1)
    s2_m = _sum_powers(m_lo, m_hi, 2)
    ramp = np.where((disc > 0.0) & (count > 0.0), alpha * count + beta * s1_m + gamma * s2_m, 0.0)
    v_p = np.maximum(v + dt * (a * p - c * p * (p + 1.0) / 2.0), 0.0)
    tail = braking_distance(v_p, a_max, dt) / dt - v_p  # the steps after m = P at −a_max
    return dt * (np.maximum(ramp, 0.0) + np.maximum(tail, 0.0))


def _sum_powers(lo: np.ndarray, hi: np.ndarray, power: int) -> np.ndarray:
    """``Σ_{m=lo}^{hi} m^power`` for integer-valued ``lo ≤ hi`` (0 where ``hi < lo``)."""

    def prefix(k: np.ndarray) -> np.ndarray:  # Σ_{m=0}^{k} m^power, k >= -1
        if power == 1:
            return k * (k + 1.0) / 2.0
        return k * (k + 1.0) * (2.0 * k + 1.0) / 6.0

    return np.where(hi >= lo, prefix(hi) - prefix(lo - 1.0), 0.0)


def _jerk_position_bound(
    q: np.ndarray,
    v_prev: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    room: np.ndarray,
    a_max: np.ndarray,
    j_max: np.ndarray,
    dt: float,
) -> np.ndarray:
    """Largest ``v ∈ [lo, hi]`` with ``jerk_stop_distance(v, (v − v_prev)/dt) ≤ room`` (the
    ``+`` direction; ``lo`` where even ``lo`` stops too late, ``+inf`` where ``hi`` fits)."""

    out = np.full(q.shape[0], np.inf)
    # cheap screen: the stop from hi moves at most at v_pk = |hi| + a⁺dt + a⁺²/(2 j_max) for at
    # most (a⁺ + a_max)/(j_max dt) + v_pk/(a_max dt) + 2 steps; joints with more room are free
    acc = np.maximum((hi - v_prev) / dt, 0.0)
    v_pk = np.abs(hi) + acc * dt + acc * acc / (2.0 * j_max)
    steps = (acc + a_max) / (j_max * dt) + v_pk / (a_max * dt) + 2.0
    near = np.flatnonzero(room <= v_pk * dt * steps)
    if near.size == 0:
        return out
    for i in near:  # a few joints at most: scalar arithmetic beats numpy on tiny arrays
        out[i] = _jerk_bound_1(
            float(v_prev[i]), float(lo[i]), float(hi[i]), float(room[i]),
            float(a_max[i]), float(j_max[i]), dt,
        )  # fmt: skip
    return out


def _stop_distance_1(v: float, a: float, a_max: float, j_max: float, dt: float) -> float:
    """:func:`jerk_stop_distance` for one joint, in scalar arithmetic (the same formulas)."""
    c = j_max * dt
    p = max(math.ceil((a + a_max) / c) - 1.0, 0.0)
    alpha, beta, gamma = v, dt * (a - 0.5 * c), -0.5 * dt * c
    disc = beta * beta - 4.0 * alpha * gamma
    ramp = 0.0
    if disc > 0.0:
        root = math.sqrt(disc)
        m_lo = max(math.floor((-beta + root) / (2.0 * gamma)) + 1.0, 0.0)
        m_hi = min(math.ceil((-beta - root) / (2.0 * gamma)) - 1.0, p)
        if m_hi >= m_lo:
            s1 = m_hi * (m_hi + 1.0) / 2.0 - (m_lo - 1.0) * m_lo / 2.0
            s2 = (
                m_hi * (m_hi + 1.0) * (2.0 * m_hi + 1.0) - (m_lo - 1.0) * m_lo * (2.0 * m_lo - 1.0)
            ) / 6.0
            ramp = max(alpha * (m_hi - m_lo + 1.0) + beta * s1 + gamma * s2, 0.0)
    v_p = max(v + dt * (a * p - c * p * (p + 1.0) / 2.0), 0.0)
    step = a_max * dt
    m = math.floor(v_p / step)
    tail = (v_p * (m + 1.0) - step * m * (m + 1.0) / 2.0) - v_p  # braking_distance / dt − v_p
    return dt * (ramp + max(tail, 0.0))


def _jerk_bound_1(
    v_prev: float, lo: float, hi: float, room: float, a_max: float, j_max: float, dt: float
) -> float:
    """Largest ``v ∈ [lo, hi]`` whose jerk-limited stop fits in ``room`` (one joint): ``inf`` if
    ``hi`` fits, ``lo`` if nothing does; Illinois iteration, the result always fits."""

    def excess(v: float) -> float:  # > 0: stops too late
        return _stop_distance_1(v, (v - v_prev) / dt, a_max, j_max, dt) - room

    f_hi = excess(hi)
    if f_hi <= 0.0:
        return math.inf
    x_lo, x_hi = lo, hi
    f_lo = excess(lo)
    if f_lo > 0.0:
        return lo
    # Illinois (regula falsi with halving) on the bracket [x_lo fits, x_hi does not]: E is
    # increasing and piecewise smooth, so it converges superlinearly; x_lo always fits.
    side = 0
    for _ in range(40):
        if x_hi - x_lo <= 1e-14 * max(1.0, abs(x_hi)):
            break
        denom = f_hi - f_lo
        x = x_hi - f_hi * (x_hi - x_lo) / denom if denom > 0.0 else 0.5 * (x_lo + x_hi)
        if not x_lo < x < x_hi:
            x = 0.5 * (x_lo + x_hi)
        f = excess(x)
        if f <= 0.0:
            x_lo, f_lo = x, f
            if side < 0:
                f_hi *= 0.5
            side = -1
        else:
            x_hi, f_hi = x, f
            if side > 0:
                f_lo *= 0.5
            side = 1
    return x_lo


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
    # Outside means beyond the rounding of q + v dt (16 ε max(1, |q|)); a joint within it is at
    # its limit (no room: no outward motion), not given a full-acceleration return.
    slack = OUTSIDE_SLACK * np.maximum(1.0, np.abs(q))
    above = q > limits.q_max + slack
    below = q < limits.q_min - slack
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
        jmax = limits.j_max
        jerk_lo = v_prev + (a0 - jmax * dt) * dt
        jerk_hi = v_prev + (a0 + jmax * dt) * dt
        # jerk-aware viability (module doc), ranked with the position bound
        via_hi = v_prev + dt * braking_velocity(np.maximum(vmax - v_prev, 0.0), jmax, dt)
        via_lo = v_prev - dt * braking_velocity(np.maximum(vmax + v_prev, 0.0), jmax, dt)
        inside = ~(above | below)
        search_lo, search_hi = np.maximum(lo, jerk_lo), np.minimum(hi, jerk_hi)
        empty = search_lo > search_hi
        search_lo, search_hi = np.where(empty, lo, search_lo), np.where(empty, hi, search_hi)
        a_max = limits.a_max
        up = _jerk_position_bound(
            q, v_prev, search_lo, search_hi, limits.q_max - q, a_max, jmax, dt
        )
        down = -_jerk_position_bound(
            -q, -v_prev, -search_hi, -search_lo, q - limits.q_min, a_max, jmax, dt
        )
        via_hi = np.where(inside, np.minimum(via_hi, up), np.inf)
        via_lo = np.where(inside, np.maximum(via_lo, down), -np.inf)
        new_hi = np.clip(via_hi, lo, hi)
        new_lo = np.clip(via_lo, lo, new_hi)
        hi_src = np.where(new_hi < hi, BoundSource.POSITION, hi_src)
        lo_src = np.where(new_lo > lo, BoundSource.POSITION, lo_src)
        lo, hi = new_lo, new_hi
        # relaxed: the jerk interval misses the box by more than the rounding of the bounds,
        # a position rounding 16 ε |q| seen as a velocity over dt (a jerk error < 1e-8 rad/s³
        # at dt = 1 ms, far below what check_limits resolves)
        eps = np.finfo(float).eps
        tol = 1e-12 * np.maximum(1.0, np.abs(v_prev)) + 16.0 * eps * np.maximum(1.0, np.abs(q)) / dt
        relaxed = (jerk_hi < lo - tol) | (jerk_lo > hi + tol)
        new_lo = np.clip(jerk_lo, lo, hi)
        new_hi = np.clip(jerk_hi, lo, hi)
        lo_src = np.where(new_lo > lo, BoundSource.JERK, lo_src)
        hi_src = np.where(new_hi < hi, BoundSource.JERK, hi_src)
        lo, hi = new_lo, new_hi
    return JointBox(lo, hi, lo_src.astype(np.int8), hi_src.astype(np.int8), relaxed)
