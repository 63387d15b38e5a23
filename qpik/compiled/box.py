r"""The joint box of :mod:`qpik.bounds`, written once: braking, jerk stop, precedence.

Every formula of the box lives here, as element-wise code (:mod:`qpik.compiled.jit`): the
compiled hot path runs it joint by joint on scalars (:func:`joint_box_kernel`), and
:mod:`qpik.bounds` runs the same functions on whole joint vectors (:func:`array_run`). The
derivations are in :mod:`qpik.bounds`' module docstring; ``dt`` is the control period [s],
velocities in rad/s, distances in rad.
"""

from __future__ import annotations

import functools
from types import SimpleNamespace

import numpy as np

from .jit import ARRAY_PRIMITIVES, clip, jit, maximum, minimum, plain_namespace, where

#: a joint is outside its range only beyond ``OUTSIDE_SLACK · max(1, |q|)`` [rad] (rounding)
OUTSIDE_SLACK = 16.0 * float(np.finfo(float).eps)
_EPS = float(np.finfo(float).eps)
# BoundSource codes (qpik.bounds.BoundSource), as floats for the kernels' buffers
SRC_ACC, SRC_VEL, SRC_POS, SRC_JERK = 0.0, 1.0, 2.0, 3.0


@jit()
def braking_distance(v, a_max, dt):
    r"""Sampled braking distance from speed ``v >= 0``:
    :math:`D(v) = dt\,(v (m+1) - a\,dt\,m(m+1)/2)`, :math:`m = \lfloor v/(a\,dt) \rfloor`."""
    step = a_max * dt
    m = np.floor(v / step)
    return dt * (v * (m + 1.0) - step * m * (m + 1.0) / 2.0)


@jit()
def braking_velocity(s, a_max, dt):
    r"""Largest ``v >= 0`` with ``D(v) <= s`` (``+inf`` for ``s = +inf``):
    :math:`m = \lfloor(\sqrt{1 + 8 s/(a\,dt^2)} - 1)/2\rfloor`,
    :math:`D^{-1}(s) = (s/dt + a\,dt\,m(m+1)/2)/(m+1)`, ``s`` clipped at 0."""
    s = maximum(s, 0.0)
    step = a_max * dt
    m = np.floor((np.sqrt(1.0 + 8.0 * s / (step * dt)) - 1.0) / 2.0)
    v = (s / dt + step * m * (m + 1.0) / 2.0) / (m + 1.0)
    return where(np.isfinite(s), v, np.inf)


@jit()
def _prefix_sum(k, power):
    """``Σ_{m=0}^{k} m^power`` (``power`` 1 or 2), ``k >= -1``."""
    if power == 1:
        return k * (k + 1.0) / 2.0
    return k * (k + 1.0) * (2.0 * k + 1.0) / 6.0


@jit()
def sum_powers(lo, hi, power):
    """``Σ_{m=lo}^{hi} m^power`` for integer-valued ``lo``, ``hi`` (0 where ``hi < lo``)."""
    return where(hi >= lo, _prefix_sum(hi, power) - _prefix_sum(lo - 1.0, power), 0.0)


@jit()
def jerk_stop_distance(v, a, a_max, j_max, dt):
    r"""Distance covered by the jerk-limited sampled stop (:func:`qpik.bounds.jerk_stop_distance`).

    One step at ``v`` (reached with acceleration ``a``), then ``a_m = max(a − m c, −a_max)``,
    ``c = j_max dt``: :math:`E = dt \sum_m \max(v_m, 0)`; the ramp's
    :math:`v_m = \alpha + \beta m + \gamma m^2` summed in closed form between its roots, the
    rest the sampled braking distance :func:`braking_distance` of ``v_P``.
    """
    c = j_max * dt
    p = maximum(np.ceil((a + a_max) / c) - 1.0, 0.0)
    alpha, beta, gamma = v, dt * (a - 0.5 * c), -0.5 * dt * c
    disc = beta * beta - 4.0 * alpha * gamma
    root = np.sqrt(maximum(disc, 0.0))
    r1 = (-beta + root) / (2.0 * gamma)  # γ < 0: the smaller root
    r2 = (-beta - root) / (2.0 * gamma)
    m_lo = maximum(np.floor(r1) + 1.0, 0.0)
    m_hi = minimum(np.ceil(r2) - 1.0, p)
    count = maximum(m_hi - m_lo + 1.0, 0.0)
    s1 = sum_powers(m_lo, m_hi, 1)
    s2 = sum_powers(m_lo, m_hi, 2)
    ramp = where((disc > 0.0) & (count > 0.0), alpha * count + beta * s1 + gamma * s2, 0.0)
    v_p = maximum(v + dt * (a * p - c * p * (p + 1.0) / 2.0), 0.0)
    tail = braking_distance(v_p, a_max, dt) / dt - v_p  # the steps after m = P at −a_max
    return dt * (maximum(ramp, 0.0) + maximum(tail, 0.0))


@jit()
def jerk_position_bound(v_prev, lo, hi, room, a_max, j_max, dt):
    """Largest ``v ∈ [lo, hi]`` whose jerk-limited stop fits in ``room`` [rad], one joint
    (scalars only): ``+inf`` if ``hi`` fits, ``lo`` if nothing does.

    A screen first (the stop from ``hi`` moves at most at ``|hi| + a⁺dt + a⁺²/(2 j_max)`` for at
    most ``(a⁺ + a_max)/(j_max dt) + v_pk/(a_max dt) + 2`` steps: more room is free), then an
    Illinois iteration (regula falsi with halving) on the bracket ``[fits, does not]``, stopped
    at ``1e-14 max(1, |v|)``; the result always fits.
    """
    acc = max((hi - v_prev) / dt, 0.0)
    v_pk = abs(hi) + acc * dt + acc * acc / (2.0 * j_max)
    steps = (acc + a_max) / (j_max * dt) + v_pk / (a_max * dt) + 2.0
    if not room <= v_pk * dt * steps:
        return np.inf
    f_hi = jerk_stop_distance(hi, (hi - v_prev) / dt, a_max, j_max, dt) - room
    if not f_hi > 0.0:
        return np.inf
    x_lo, x_hi = lo, hi
    f_lo = jerk_stop_distance(lo, (lo - v_prev) / dt, a_max, j_max, dt) - room
    if f_lo > 0.0:
        return lo
    side = 0.0
    for _ in range(40):
        if x_hi - x_lo <= 1e-14 * max(1.0, abs(x_hi)):
            break
        denom = f_hi - f_lo
        x = x_hi - f_hi * (x_hi - x_lo) / denom if denom > 0.0 else 0.5 * (x_lo + x_hi)
        if not (x > x_lo and x < x_hi):
            x = 0.5 * (x_lo + x_hi)
        f = jerk_stop_distance(x, (x - v_prev) / dt, a_max, j_max, dt) - room
        if f <= 0.0:
            if side < 0.0:
                f_hi = 0.5 * f_hi
            f_lo, x_lo, side = f, x, -1.0
        else:
            if side > 0.0:
                f_lo = 0.5 * f_lo
            f_hi, x_hi, side = f, x, 1.0
    return x_lo


@jit()
def joint_bounds(q, v_prev, a_prev, q_min, q_max, v_max, a_max, j_max, dt, use_jerk):
    """The box edges of :func:`qpik.bounds.joint_box`, element-wise (its module doc).

    Returns ``(lo, hi, lo_src, hi_src, relaxed)``: edges [rad/s], float-coded
    :class:`~qpik.bounds.BoundSource` of each edge, and whether the jerk interval missed the
    box by more than the rounding of the bounds. ``use_jerk`` adds the jerk-aware viability
    bounds and the jerk interval (``j_max`` [rad/s³], ``a_prev`` [rad/s²]).
    """
    acc_lo = v_prev - a_max * dt
    acc_hi = v_prev + a_max * dt
    # position with exact sampled braking; outside the range (beyond the rounding of q + v dt)
    # the fastest braking-safe return velocity, a point the clipping below makes reachable
    up = braking_velocity(q_max - q, a_max, dt)
    down = braking_velocity(q - q_min, a_max, dt)
    slack = OUTSIDE_SLACK * maximum(1.0, abs(q))
    above = q > q_max + slack
    below = q < q_min - slack
    pos_hi = where(above, -minimum(down, v_max), up)
    pos_lo = where(below, minimum(up, v_max), -down)
    pos_hi = where(below, pos_lo, pos_hi)
    pos_lo = where(above, pos_hi, pos_lo)
    # velocity clipped into acceleration
    vel_lo = clip(-v_max, acc_lo, acc_hi)
    vel_hi = clip(v_max, acc_lo, acc_hi)
    lo_src = where(vel_lo > acc_lo, SRC_VEL, SRC_ACC)
    hi_src = where(vel_hi < acc_hi, SRC_VEL, SRC_ACC)
    # position clipped into (velocity ∩ acceleration)
    lo = clip(pos_lo, vel_lo, vel_hi)
    hi = clip(pos_hi, vel_lo, vel_hi)
    lo_src = where(lo > vel_lo, SRC_POS, lo_src)
    hi_src = where(hi < vel_hi, SRC_POS, hi_src)
    relaxed = q != q  # False
    if use_jerk:
        jerk_lo = v_prev + (a_prev - j_max * dt) * dt
        jerk_hi = v_prev + (a_prev + j_max * dt) * dt
        # jerk-aware viability, ranked with the position bound (qpik.bounds module doc)
        via_hi = v_prev + dt * braking_velocity(maximum(v_max - v_prev, 0.0), j_max, dt)
        via_lo = v_prev - dt * braking_velocity(maximum(v_max + v_prev, 0.0), j_max, dt)
        search_lo, search_hi = maximum(lo, jerk_lo), minimum(hi, jerk_hi)
        empty = search_lo > search_hi
        search_lo, search_hi = where(empty, lo, search_lo), where(empty, hi, search_hi)
        up_j = jerk_position_bound(v_prev, search_lo, search_hi, q_max - q, a_max, j_max, dt)
        down_j = -jerk_position_bound(-v_prev, -search_hi, -search_lo, q - q_min, a_max, j_max, dt)
        outside = above | below
        via_hi = where(outside, np.inf, minimum(via_hi, up_j))
        via_lo = where(outside, -np.inf, maximum(via_lo, down_j))
        new_hi = clip(via_hi, lo, hi)
        new_lo = clip(via_lo, lo, new_hi)
        hi_src = where(new_hi < hi, SRC_POS, hi_src)
        lo_src = where(new_lo > lo, SRC_POS, lo_src)
        lo, hi = new_lo, new_hi
        # relaxed: missed by more than the rounding of the bounds, a position rounding
        # 16 ε |q| seen as a velocity over dt (a jerk error < 1e-8 rad/s³ at dt = 1 ms)
        tol = 1e-12 * maximum(1.0, abs(v_prev)) + 16.0 * _EPS * maximum(1.0, abs(q)) / dt
        relaxed = (jerk_hi < lo - tol) | (jerk_lo > hi + tol)
        new_lo = clip(jerk_lo, lo, hi)
        new_hi = clip(jerk_hi, lo, hi)
        lo_src = where(new_lo > lo, SRC_JERK, lo_src)
        hi_src = where(new_hi < hi, SRC_JERK, hi_src)
        lo, hi = new_lo, new_hi
    return lo, hi, lo_src, hi_src, relaxed


@jit()
def joint_box_kernel(q, v_prev, a_prev, dt, use_jerk, lim, lo, hi, lo_src, hi_src, relaxed):
    """:func:`joint_bounds` joint by joint into ``lo, hi`` [rad/s], ``lo_src, hi_src`` and
    ``relaxed`` (0/1).

    ``lim`` (6, n): ``q_min, q_max`` [rad], ``v_max`` [rad/s], ``a_max`` [rad/s²], ``j_max``
    [rad/s³] and the pressed margin of the progress ratio [rad]. ``a_prev`` of length 0 means
    zero previous acceleration.
    """
    for i in range(q.shape[0]):
        a0 = a_prev[i] if a_prev.shape[0] > 0 else 0.0
        b = joint_bounds(
            q[i], v_prev[i], a0, lim[0, i], lim[1, i], lim[2, i], lim[3, i], lim[4, i], dt, use_jerk
        )
        lo[i], hi[i], lo_src[i], hi_src[i] = b[0], b[1], b[2], b[3]
        relaxed[i] = 1.0 if b[4] else 0.0


@functools.cache
def plain_run() -> SimpleNamespace:
    """This module's kernels as plain Python on scalars (the compiled run, uncompiled)."""
    import sys

    return plain_namespace([sys.modules[__name__]])


def _jerk_position_bound_each(v_prev, lo, hi, room, a_max, j_max, dt):
    """:func:`jerk_position_bound` joint by joint on vectors (it iterates per joint)."""
    scalar = plain_run().jerk_position_bound
    vectors = np.broadcast_arrays(v_prev, lo, hi, room, a_max, j_max)
    out = np.empty(vectors[0].shape)
    for i in np.ndindex(out.shape):
        out[i] = scalar(*(float(x[i]) for x in vectors), dt)
    return out


@functools.cache
def array_run() -> SimpleNamespace:
    """This module's element-wise kernels on whole vectors (module doc of
    :mod:`qpik.compiled.jit`): the run :mod:`qpik.bounds` uses."""
    import sys

    overrides = {**ARRAY_PRIMITIVES, "jerk_position_bound": _jerk_position_bound_each}
    return plain_namespace([sys.modules[__name__]], overrides)
