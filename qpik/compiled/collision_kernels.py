r"""Collision rows of the primitive pairs in one kernel (compiled with numba, else plain Python).

:func:`collision_rows` computes, for every pair of a :class:`~qpik.limits.CollisionLimit` whose
shapes are spheres, capsules, planes or a box with a sphere, the formulas of
:mod:`qpik.collision.distance` (signed distance, normal, witness points) and of
:mod:`qpik.limits.collision` (the row ``nᵀ J_a(p_a) − nᵀ J_b(p_b)`` and its right-hand side
``min(ξ g/dt, D⁻¹(g)) + nᵀ ṗ_obs``), written once and run compiled or plain (the tests compare
both with the numpy reference to 1e-12).

Shape codes are :mod:`qpik.collision.shapes`' (0 sphere, 1 capsule, 3 box, 4 plane).
"""

from __future__ import annotations

import functools
import sys
from types import SimpleNamespace

import numpy as np

from . import box as _box
from .jit import jit, plain_namespace

SPHERE, CAPSULE, BOX, PLANE = 0, 1, 3, 4
#: share of the deceleration the joint box can give a pair's distance, ``Σ_j |G_j| a_max,j``,
#: that its braking bound plans with (the rest is room for the curvature of the motion, the
#: obstacle and the other rows)
BRAKE_SHARE = 0.5
#: samples of the joint box's braking path each pair's braking-path row is read at (at
#: ``T/4, T/2, 3T/4, T``, :func:`brake_point`)
BRAKE_SAMPLES = 4


@jit()
def _segment_params(p1, d1, p2, d2):
    """``(s, t)`` of the closest points ``p1 + s d1``, ``p2 + t d2`` (Ericson 5.1.9)."""
    eps2 = 1e-24
    r0, r1, r2 = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    f = d2[0] * r0 + d2[1] * r1 + d2[2] * r2
    if a <= eps2 and e <= eps2:
        return 0.0, 0.0
    if a <= eps2:
        return 0.0, min(max(f / e, 0.0), 1.0)
    c = d1[0] * r0 + d1[1] * r1 + d1[2] * r2
    if e <= eps2:
        return min(max(-c / a, 0.0), 1.0), 0.0
    b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    denom = a * e - b * b
    s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > 0.0 else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        return min(max(-c / a, 0.0), 1.0), 0.0
    if t > 1.0:
        return min(max((b - c) / a, 0.0), 1.0), 1.0
    return s, t


@jit()
def _contact(ta, ka, ra, ha, ea, tb, kb, rb, hb, eb, out):
    """Contact of shape a at ``ta`` and b at ``tb`` into ``out`` (10,): ``d, n, pa, pb``.

    ``k`` kind, ``r`` radius, ``h`` half length, ``e`` (3,) half extents. Returns False for a
    pair this kernel does not handle."""
    if kb == PLANE or (ka == SPHERE and kb == BOX):  # the ordered kernel takes them as (b, a)
        if not _ordered(tb, kb, rb, hb, eb, ta, ka, ra, ha, ea, out):
            return False
        for i in range(3):
            out[1 + i] = -out[1 + i]
            out[4 + i], out[7 + i] = out[7 + i], out[4 + i]
        return True
    return _ordered(ta, ka, ra, ha, ea, tb, kb, rb, hb, eb, out)


@jit()
def _ordered(ta, ka, ra, ha, ea, tb, kb, rb, hb, eb, out):
    """:func:`_contact` for a plane ``a``, two round shapes, or a box ``a`` with a sphere."""
    if ka == PLANE:
        n0, n1, n2 = ta[0, 2], ta[1, 2], ta[2, 2]
        z0, z1, z2 = tb[0, 2], tb[1, 2], tb[2, 2]
        c0, c1, c2 = tb[0, 3], tb[1, 3], tb[2, 3]
        if kb == BOX:
            p0, p1, p2 = c0, c1, c2
            for k in range(3):
                s = n0 * tb[0, k] + n1 * tb[1, k] + n2 * tb[2, k]
                sg = -1.0 if s > 0.0 else (1.0 if s < 0.0 else 0.0)
                p0 += sg * eb[k] * tb[0, k]
                p1 += sg * eb[k] * tb[1, k]
                p2 += sg * eb[k] * tb[2, k]
        elif kb == SPHERE or kb == CAPSULE:
            s = n0 * z0 + n1 * z1 + n2 * z2
            sg = -1.0 if s > 0.0 else (1.0 if s < 0.0 else 0.0)
            p0 = c0 + sg * hb * z0 - rb * n0
            p1 = c1 + sg * hb * z1 - rb * n1
            p2 = c2 + sg * hb * z2 - rb * n2
        else:
            return False
        d = n0 * (p0 - ta[0, 3]) + n1 * (p1 - ta[1, 3]) + n2 * (p2 - ta[2, 3])
        out[0], out[1], out[2], out[3] = d, n0, n1, n2
        out[4], out[5], out[6] = p0 - d * n0, p1 - d * n1, p2 - d * n2
        out[7], out[8], out[9] = p0, p1, p2
        return True
    round_a = ka == SPHERE or ka == CAPSULE
    round_b = kb == SPHERE or kb == CAPSULE
    if round_a and round_b:
        a0 = (ta[0, 3] - ha * ta[0, 2], ta[1, 3] - ha * ta[1, 2], ta[2, 3] - ha * ta[2, 2])
        da = (2.0 * ha * ta[0, 2], 2.0 * ha * ta[1, 2], 2.0 * ha * ta[2, 2])
        b0 = (tb[0, 3] - hb * tb[0, 2], tb[1, 3] - hb * tb[1, 2], tb[2, 3] - hb * tb[2, 2])
        db = (2.0 * hb * tb[0, 2], 2.0 * hb * tb[1, 2], 2.0 * hb * tb[2, 2])
        s, t = _segment_params(a0, da, b0, db)
        ca = (a0[0] + s * da[0], a0[1] + s * da[1], a0[2] + s * da[2])
        cb = (b0[0] + t * db[0], b0[1] + t * db[1], b0[2] + t * db[2])
        g0, g1, g2 = cb[0] - ca[0], cb[1] - ca[1], cb[2] - ca[2]
        dist = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        if dist > 1e-12:
            n0, n1, n2 = g0 / dist, g1 / dist, g2 / dist
        else:  # coinciding cores: any direction; the one orthogonal to a's axis (or z)
            n0, n1, n2 = 0.0, 0.0, 1.0
        out[0], out[1], out[2], out[3] = dist - ra - rb, n0, n1, n2
        out[4], out[5], out[6] = ca[0] + ra * n0, ca[1] + ra * n1, ca[2] + ra * n2
        out[7], out[8], out[9] = cb[0] - rb * n0, cb[1] - rb * n1, cb[2] - rb * n2
        return True
    if ka == BOX and kb == SPHERE:
        loc = np.empty(3)
        cl = np.empty(3)
        for k in range(3):
            loc[k] = (
                ta[0, k] * (tb[0, 3] - ta[0, 3])
                + ta[1, k] * (tb[1, 3] - ta[1, 3])
                + ta[2, k] * (tb[2, 3] - ta[2, 3])
            )
            cl[k] = min(max(loc[k], -ea[k]), ea[k])
        g0, g1, g2 = loc[0] - cl[0], loc[1] - cl[1], loc[2] - cl[2]
        dist = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        if dist > 0.0:
            d = dist - rb
            u = (g0 / dist, g1 / dist, g2 / dist)
        else:
            best, kk = np.inf, 0
            for k in range(3):
                depth = ea[k] - abs(loc[k])
                if depth < best:
                    best, kk = depth, k
            sg = 1.0 if loc[kk] >= 0.0 else -1.0
            cl[0], cl[1], cl[2] = loc[0], loc[1], loc[2]
            cl[kk] = sg * ea[kk]
            d = -best - rb
            u = (sg if kk == 0 else 0.0, sg if kk == 1 else 0.0, sg if kk == 2 else 0.0)
        for r in range(3):
            nr = ta[r, 0] * u[0] + ta[r, 1] * u[1] + ta[r, 2] * u[2]
            out[1 + r] = nr
            out[4 + r] = ta[r, 3] + ta[r, 0] * cl[0] + ta[r, 1] * cl[1] + ta[r, 2] * cl[2]
            out[7 + r] = tb[r, 3] - rb * nr
        out[0] = d
        return True
    return False


@jit()
def _add_point_row(G, row, sign, body, n0, n1, n2, p0, p1, p2, axes, points, prismatic):
    """``G[row] += sign nᵀ J_p`` for the point ``p`` on ``body`` (:mod:`qpik.robots.frames`)."""
    for j in range(body):
        z0, z1, z2 = axes[j, 0], axes[j, 1], axes[j, 2]
        if prismatic[j] != 0.0:
            c0, c1, c2 = z0, z1, z2
        else:
            r0, r1, r2 = p0 - points[j, 0], p1 - points[j, 1], p2 - points[j, 2]
            c0, c1, c2 = z1 * r2 - z2 * r1, z2 * r0 - z0 * r2, z0 * r1 - z1 * r0
        G[row, j] += sign * (n0 * c0 + n1 * c1 + n2 * c2)


@jit()
def _start_row(G, row, body, out, axes, points, prismatic):
    """``G[row] = nᵀ J_a(p_a)``: shape a's part of a pair's row (``out`` of :func:`_contact`)."""
    for c in range(G.shape[1]):
        G[row, c] = 0.0
    _add_point_row(G, row, 1.0, body, out[1], out[2], out[3], out[4], out[5], out[6], axes,
                   points, prismatic)  # fmt: skip


@jit()
def row_reach(G, row, v_max):
    """``Σ_j |G_row,j| v_max,j``: the largest ``G_row v`` inside the velocity limits."""
    acc = 0.0
    for j in range(G.shape[1]):
        acc += abs(G[row, j]) * v_max[j]
    return acc


@jit()
def approach_bound(d, d_min, gain, a_brake, dt):
    """``min(ξ g/dt, D⁻¹(g))`` for ``g = d − d_min ≥ 0``, ``ξ g/dt`` below; ``ξ = min(1, k dt)``
    (``D⁻¹`` the sampled braking inverse at ``a_brake``: :func:`qpik.compiled.box.braking_velocity`)
    """
    gap = d - d_min
    xi = min(1.0, gain * dt)
    if gap < 0.0:
        return xi * gap / dt
    return min(xi * gap / dt, _box.braking_velocity(gap, a_brake, dt))


@jit()
def pair_rows(
    poses, axes, points, prismatic, body, kind, radius, half, ext,
    pairs, obs_pose, obs_twist, obs_kind, obs_radius, obs_half, obs_ext, obs_pairs,
    G, dist, extra,
):  # fmt: skip
    """Every pair's row ``nᵀ J_a(p_a) − nᵀ J_b(p_b)`` into ``G`` (p, n), its distance into
    ``dist`` (p,) and the obstacle term ``nᵀ ṗ_obs(p_b)`` into ``extra`` (p,) (0 for a robot
    pair), self pairs first; False when a pair is not a primitive pair of this kernel.
    Arguments as :func:`collision_rows`'."""
    out = np.empty(10)
    n_self = pairs.shape[0]
    for m in range(n_self):
        i, j = pairs[m, 0], pairs[m, 1]
        ok = _contact(poses[i], kind[i], radius[i], half[i], ext[i],
                      poses[j], kind[j], radius[j], half[j], ext[j], out)  # fmt: skip
        if not ok:
            return False
        _start_row(G, m, body[i], out, axes, points, prismatic)
        _add_point_row(G, m, -1.0, body[j], out[1], out[2], out[3],
                       out[7], out[8], out[9], axes, points, prismatic)  # fmt: skip
        dist[m], extra[m] = out[0], 0.0
    for m in range(obs_pairs.shape[0]):
        i, k = obs_pairs[m, 0], obs_pairs[m, 1]
        row = n_self + m
        ok = _contact(poses[i], kind[i], radius[i], half[i], ext[i], obs_pose[k], obs_kind[k],
                      obs_radius[k], obs_half[k], obs_ext[k], out)  # fmt: skip
        if not ok:
            return False
        _start_row(G, row, body[i], out, axes, points, prismatic)
        # the obstacle's velocity at its witness point: ṗ + ω × (p_b − origin)
        w0, w1, w2 = obs_twist[k, 3], obs_twist[k, 4], obs_twist[k, 5]
        r0 = out[7] - obs_pose[k, 0, 3]
        r1 = out[8] - obs_pose[k, 1, 3]
        r2 = out[9] - obs_pose[k, 2, 3]
        u0 = obs_twist[k, 0] + w1 * r2 - w2 * r1
        u1 = obs_twist[k, 1] + w2 * r0 - w0 * r2
        u2 = obs_twist[k, 2] + w0 * r1 - w1 * r0
        dist[row], extra[row] = out[0], out[1] * u0 + out[2] * u1 + out[3] * u2
    return True


@jit()
def finish_rows(G_all, dist, extra, d_min, d_influence, gain, a_brake, dt, v_max, a_max, G, h):
    """The right-hand sides of the rows of :func:`pair_rows` and the distance cut: pair ``m``'s
    row goes to ``G``, ``h`` (in pair order) when ``dist_m ≤ d_influence`` or when its bound
    ``h_m`` is below ``Σ_j |G_m,j| v_max,j``; ``h_m = min(ξ g/dt, D⁻¹(g)) + extra_m``, ``D⁻¹`` at
    ``min(a_brake, BRAKE_SHARE Σ_j |G_m,j| a_max,j)``. Returns the number of rows."""
    rows = 0
    n = G_all.shape[1]
    for m in range(G_all.shape[0]):
        a_eff = min(a_brake, BRAKE_SHARE * row_reach(G_all, m, a_max))
        bound = approach_bound(dist[m], d_min, gain, a_eff, dt) + extra[m]
        if dist[m] <= d_influence or bound < row_reach(G_all, m, v_max):
            for c in range(n):
                G[rows, c] = G_all[m, c]
            h[rows] = bound
            rows += 1
    return rows


@jit()
def brake_point(q, v, dt, ramp, a_max, frac, qs, D):
    r"""The joint box's braking from the command ``v`` (n,) [rad/s] at ``q`` (n,), sampled at
    ``t = frac · T``, ``T = max_j |v_j| / a_max,j``: every joint keeps ``v_j`` for the step and
    the jerk ramp (``dt + ramp``), then decelerates at ``a_max,j`` until it stops,

    .. math:: q_j(t) = q_j + v_j (dt + c) + v_j τ_j − ½ a_{max,j}\,\mathrm{sgn}(v_j) τ_j^2,
       \quad τ_j = \min(t, |v_j| / a_{max,j}),

    into ``qs`` (n,), and ``∂q_j(t)/∂v_j = dt + c + τ_j`` (``t`` held) into ``D`` (n,). Returns
    the sample's time ``dt + c + t`` [s] from now (what its row is divided by,
    :func:`brake_rows`)."""
    n = q.shape[0]
    T = 0.0
    for j in range(n):
        if a_max[j] < np.inf:
            T = max(T, abs(v[j]) / a_max[j])
    t = frac * T
    for j in range(n):
        tau = min(t, abs(v[j]) / a_max[j]) if a_max[j] < np.inf else 0.0
        step = v[j] * tau
        if tau > 0.0:
            step -= 0.5 * a_max[j] * np.sign(v[j]) * tau * tau
        qs[j] = q[j] + v[j] * (dt + ramp) + step
        D[j] = dt + ramp + tau
    return dt + ramp + t


@jit()
def keep_closest(G_s, dist_s, D, t_s, d_best, t_best, G_best):
    """Per pair ``m``, keep the braking sample with the smallest distance: where ``dist_s[m] <
    d_best[m] − 1e-12`` (a pair whose joints have stopped keeps its earlier sample, whatever
    the rounding), ``d_best[m] = dist_s[m]``, ``t_best[m] = t_s`` and ``G_best[m] = G_s[m] ⊙
    D`` (the row's derivative along the braking path, :func:`brake_point`)."""
    for m in range(G_s.shape[0]):
        if dist_s[m] < d_best[m] - 1e-12:
            d_best[m], t_best[m] = dist_s[m], t_s
            for j in range(G_s.shape[1]):
                G_best[m, j] = G_s[m, j] * D[j]


@jit()
def brake_rows(G_best, d_best, t_best, v, d_min, d_influence, G, h, start):
    r"""The braking-path rows (``docs/design.md`` §13) of the pairs whose closest braking sample
    is within ``d_influence``, in pair order, into ``G``, ``h`` from row ``start``: pair ``m``'s
    distance there to first order in the command, ``d_m − G_best,m (v' − v) ≥ d_min``, divided
    by the sample's time ``t_m`` (a speed, as the other rows):

    .. math:: \frac{G_{best,m}}{t_m} v' \le \frac{d_m − d_{min}}{t_m} + \frac{G_{best,m}}{t_m} v.

    ``v`` (n,) the command the samples braked from. Returns the row count after them."""
    rows = start
    n = G_best.shape[1]
    for m in range(G_best.shape[0]):
        if d_best[m] <= d_influence:
            acc = 0.0
            for j in range(n):
                g = G_best[m, j] / t_best[m]
                G[rows, j] = g
                acc += g * v[j]
            h[rows] = (d_best[m] - d_min) / t_best[m] + acc
            rows += 1
    return rows


@jit()
def collision_rows(
    poses, axes, points, prismatic, body, kind, radius, half, ext,
    pairs, obs_pose, obs_twist, obs_kind, obs_radius, obs_half, obs_ext, obs_pairs,
    d_min, d_influence, gain, a_brake, dt, v_max, a_max, G, h, dist,
):  # fmt: skip
    """Fill the rows of every pair within ``d_influence``, or beyond it whose bound a command
    within the velocity limits ``v_max`` (n,) could reach, into ``G`` (p, n), ``h`` (p,) and
    every pair's distance into ``dist`` (p,); return the number of rows, or −1 when a pair is
    not a primitive pair of this kernel (the caller then runs the numpy path). The braking
    bound decelerates at ``min(a_brake, BRAKE_SHARE Σ_j |G_j| a_max,j)``, ``a_max`` (n,).

    ``poses`` (k, 4, 4) the colliders' world poses, ``body`` (k,) their bodies, ``kind``,
    ``radius``, ``half`` (k,), ``ext`` (k, 3) their shapes; ``pairs`` (p1, 2) robot pairs;
    ``obs_*`` the obstacles' poses (m, 4, 4), twists (m, 6) and shapes; ``obs_pairs`` (p2, 2)
    (collider, obstacle)."""
    p = pairs.shape[0] + obs_pairs.shape[0]
    G_all, extra = np.empty((p, G.shape[1])), np.empty(p)
    ok = pair_rows(poses, axes, points, prismatic, body, kind, radius, half, ext, pairs,
                   obs_pose, obs_twist, obs_kind, obs_radius, obs_half, obs_ext, obs_pairs,
                   G_all, dist, extra)  # fmt: skip
    if not ok:
        return -1
    return finish_rows(G_all, dist, extra, d_min, d_influence, gain, a_brake, dt, v_max, a_max,
                       G, h)  # fmt: skip


@functools.cache
def plain_run() -> SimpleNamespace:
    """The kernels of this module as plain Python, all the way down."""
    return plain_namespace([_box, sys.modules[__name__]])


def compiled_run() -> SimpleNamespace:
    """The kernels as numba compiles them (plain Python without numba)."""
    return SimpleNamespace(
        collision_rows=collision_rows,
        approach_bound=approach_bound,
        pair_rows=pair_rows,
        brake_point=brake_point,
        keep_closest=keep_closest,
        brake_rows=brake_rows,
    )
