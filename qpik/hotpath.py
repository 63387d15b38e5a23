r"""Fused hot path of the controllers' common configuration (numba).

:class:`~qpik.controller.QPController` and :class:`~qpik.controller.DLSController` hand a step
to this module when the compiled kernels are available (the ``qpik[fast]`` extra) and the
configuration is the common one: a :class:`~qpik.robots.DHChain`, the weighted priority, a
solver fast path (``daqp``, ``proxqp``, ``osqp``), and no ``G``/``h``, ``W`` or
``u_scalable`` in the call. Everything else goes through the general (numpy) path, which is
also what runs without numba. The two compute the same step (the tests compare them over random
states, bounds active or not); the hot path only removes overhead:

1. **One kernel** fills preallocated buffers with ``x``, ``J``, ``w``, ``∇w``
   (:func:`qpik._kernels.fk_jac_grad`, pivoted Gram–Schmidt form), ``z = k ∇w``, the joint box
   of :func:`qpik.bounds.joint_box` (:func:`joint_box_kernel`, same formulas, exact sampled
   braking, optional jerk) and the scaled QP of :func:`qpik.qp.weighted_qp`
   (:func:`weighted_qp_kernel`), after checking that every input is finite.
2. **The solver**, on those buffers. For ``daqp`` the same kernel also calls daqp's C routines
   ``daqp_update_ldp`` and ``daqp_solve`` on a workspace owned here (:class:`DaqpDirect`), the
   two calls ``daqp.Model.update`` and ``daqp.Model.solve`` make, without their Python
   argument handling (≈ 7 µs of the Model's ≈ 9 µs here). This binds daqp's C structs, so it
   is enabled only for the daqp releases whose headers :class:`DaqpDirect` mirrors
   (:data:`DAQP_ABI_VERSIONS`), and after a self-check against ``daqp.Model``; otherwise the
   step uses ``daqp.Model`` on the kernel's buffers. ``proxqp`` and ``osqp`` are called
   through their Python APIs on the same buffers.
3. **Finishing** in the kernel: the solver's point is rejected if not finite or farther than
   :data:`~qpik.controller.BOX_VIOLATION_TOL` outside the box, clipped into the box, the active
   joints and :func:`~qpik.controller.task_progress_ratio` computed, and the status chosen as
   in the general path.

Whenever the hot path cannot answer (an input that is not a finite float64 vector of the right
shape, a solver failure, a replaced ``controller.solver``), it returns ``None`` and the general
path runs the step from the start: its validation raises the usual errors and its fallback
(closed form scaled into the box) stays the one safety net.

Results are :class:`~qpik.controller.StepResult` instances whose array fields live in one
buffer per step; ``box`` and ``active`` are built on first access (:class:`HotStepResult`).
Like the solvers' warm starts, a hot path's buffers belong to its controller: use one
controller per thread.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.metadata
import os
import time
import warnings
from collections.abc import Callable
from types import FunctionType, SimpleNamespace
from typing import Any

import numpy as np

from . import _kernels
from ._kernels import _jit, dls_kernel, fk_jac_grad, unpack_buffer, unpack_params
from .bounds import OUTSIDE_SLACK, BoundSource, JointBox
from .controller import (
    ACTIVE_TOL,
    BOX_VIOLATION_TOL,
    PRESSED_TOL,
    UNREACHABLE_RATIO,
    StepResult,
    StepStatus,
)
from .robots.chain import DHChain
from .solvers import ACCURATE_OPTIONS, DaqpSolver, OsqpSolver, ProxqpSolver

HAVE_NUMBA: bool = _kernels.HAVE_NUMBA
"""Whether the hot path can run (it needs the compiled kernels)."""

ENABLED: bool = os.environ.get("QPIK_HOTPATH", "1") != "0"
"""Set the environment variable ``QPIK_HOTPATH=0`` to run every step on the general path."""

DAQP_ABI_VERSIONS = ("0.11.0",)
"""daqp releases whose C structs :class:`DaqpDirect` mirrors (from their ``csrc/include``)."""

# kernel return codes (>= 0: a StepStatus index into _STATUSES)
OK = 0
BAD_INPUT = -1  # a non-finite input: the general path raises the error naming it
SOLVER_FAILED = -2  # the solver failed or returned an unusable point: the general path decides
_STATUSES = (StepStatus.OPTIMAL, StepStatus.BOUND_LIMITED, StepStatus.UNREACHABLE)
_EPS = float(np.finfo(float).eps)
_EMPTY = np.zeros(0)

_ACC, _VEL, _POS, _JERK = (
    float(BoundSource.ACCELERATION),
    float(BoundSource.VELOCITY),
    float(BoundSource.POSITION),
    float(BoundSource.JERK),
)


# =========================================================================== kernels
COMPILE_ERRORS: list[str] = []
"""Kernels that failed to compile here (an untested numba/LLVM): the hot path is then off."""


def _entry(signature: str) -> Any:
    """``njit`` with an explicit signature for the kernels called from Python: an argument of
    another type (read-only, strided, another dtype) raises ``TypeError`` instead of compiling
    a new specialisation in the middle of a control loop; the caller then takes the general
    path. Plain Python (``.py_func`` set) without numba, or if compiling fails (recorded in
    :data:`COMPILE_ERRORS`; the controllers then use the general path)."""
    if not HAVE_NUMBA:
        return _kernels._plain
    import numba

    def decorate(fn: Any) -> Any:
        try:
            return numba.njit(signature, cache=True, error_model="numpy")(fn)
        except Exception as exc:  # the controllers must keep working on the general path
            COMPILE_ERRORS.append(f"{fn.__name__}: {type(exc).__name__}: {exc}")
            return _kernels._plain(fn)

    return decorate


_A = "float64[::1]"
_BUILD_SIG = f"int64({_A}, {_A}, {_A}, {_A}, {_A}, float64, float64, {_A}, {_A})"
_FINISH_SIG = f"int64({_A}, boolean, {_A}, int64)"
_DLS_SIG = f"int64({_A}, {_A}, {_A}, {_A}, float64, float64, {_A}, {_A})"
_DAQP_SIG = f"int64({_A}, {_A}, {_A}, {_A}, {_A}, float64, float64, {_A}, {_A}, int64[::1])"


@_jit()
def braking_velocity_scalar(s, a_max, dt):
    """Largest ``v >= 0`` with ``D(v) <= s`` [rad/s]: :func:`qpik.bounds.braking_velocity`."""
    if not s < np.inf:
        return np.inf
    s = max(s, 0.0)
    step = a_max * dt
    m = np.floor((np.sqrt(1.0 + 8.0 * s / (step * dt)) - 1.0) / 2.0)
    return (s / dt + step * m * (m + 1.0) / 2.0) / (m + 1.0)


@_jit()
def _clip(x, lo, hi):
    """``np.clip`` of a scalar: ``min(max(x, lo), hi)``."""
    return min(max(x, lo), hi)


@_jit()
def braking_distance_scalar(v, a_max, dt):
    """Sampled braking distance ``D(v)`` [rad]: :func:`qpik.bounds.braking_distance`."""
    step = a_max * dt
    m = np.floor(v / step)
    return dt * (v * (m + 1.0) - step * m * (m + 1.0) / 2.0)


@_jit()
def _sum_powers_scalar(lo, hi, power):
    """``Σ_{m=lo}^{hi} m^power`` (``power`` 1 or 2; 0 where ``hi < lo``)."""
    if hi < lo:
        return 0.0
    k1, k0 = hi, lo - 1.0
    if power == 1:
        return k1 * (k1 + 1.0) / 2.0 - k0 * (k0 + 1.0) / 2.0
    return k1 * (k1 + 1.0) * (2.0 * k1 + 1.0) / 6.0 - k0 * (k0 + 1.0) * (2.0 * k0 + 1.0) / 6.0


@_jit()
def jerk_stop_distance_scalar(v, a, a_max, j_max, dt):
    """Jerk-limited sampled stop distance [rad]: :func:`qpik.bounds.jerk_stop_distance`."""
    c = j_max * dt
    p = max(np.ceil((a + a_max) / c) - 1.0, 0.0)
    alpha, beta, gamma = v, dt * (a - 0.5 * c), -0.5 * dt * c
    disc = beta * beta - 4.0 * alpha * gamma
    root = np.sqrt(max(disc, 0.0))
    r1 = (-beta + root) / (2.0 * gamma)
    r2 = (-beta - root) / (2.0 * gamma)
    m_lo = max(np.floor(r1) + 1.0, 0.0)
    m_hi = min(np.ceil(r2) - 1.0, p)
    count = max(m_hi - m_lo + 1.0, 0.0)
    ramp = 0.0
    if disc > 0.0 and count > 0.0:
        s1 = _sum_powers_scalar(m_lo, m_hi, 1)
        s2 = _sum_powers_scalar(m_lo, m_hi, 2)
        ramp = alpha * count + beta * s1 + gamma * s2
    v_p = max(v + dt * (a * p - c * p * (p + 1.0) / 2.0), 0.0)
    tail = braking_distance_scalar(v_p, a_max, dt) / dt - v_p
    return dt * (max(ramp, 0.0) + max(tail, 0.0))


@_jit()
def jerk_position_bound_scalar(v_prev, lo, hi, room, a_max, j_max, dt):
    """Largest ``v ∈ [lo, hi]`` whose jerk-limited stop fits in ``room`` [rad] (``+inf`` if
    ``hi`` fits, ``lo`` if nothing does): ``qpik.bounds._jerk_position_bound`` for one joint,
    the same screen and the same Illinois iteration (stopped per joint, not for all at once)."""
    acc = max((hi - v_prev) / dt, 0.0)
    v_pk = abs(hi) + acc * dt + acc * acc / (2.0 * j_max)
    steps = (acc + a_max) / (j_max * dt) + v_pk / (a_max * dt) + 2.0
    if not room <= v_pk * dt * steps:
        return np.inf
    if not jerk_stop_distance_scalar(hi, (hi - v_prev) / dt, a_max, j_max, dt) > room:
        return np.inf
    x_lo, x_hi = lo, hi
    f_lo = jerk_stop_distance_scalar(x_lo, (x_lo - v_prev) / dt, a_max, j_max, dt) - room
    f_hi = jerk_stop_distance_scalar(x_hi, (x_hi - v_prev) / dt, a_max, j_max, dt) - room
    ok_lo = f_lo <= 0.0
    side = 0.0
    for _ in range(40):
        if x_hi - x_lo <= 1e-14 * max(1.0, abs(x_hi)):
            break
        denom = f_hi - f_lo
        x = x_hi - f_hi * (x_hi - x_lo) / denom if denom > 0.0 else 0.0
        if not (x > x_lo and x < x_hi):
            x = 0.5 * (x_lo + x_hi)
        f = jerk_stop_distance_scalar(x, (x - v_prev) / dt, a_max, j_max, dt) - room
        if f <= 0.0:
            if side < 0.0:
                f_hi = 0.5 * f_hi
            f_lo, x_lo, side = f, x, -1.0
        else:
            if side > 0.0:
                f_lo = 0.5 * f_lo
            f_hi, x_hi, side = f, x, 1.0
    return x_lo if ok_lo else lo


@_jit()
def joint_box_kernel(q, v_prev, a_prev, dt, use_jerk, lim, lo, hi, lo_src, hi_src, relaxed):
    """:func:`qpik.bounds.joint_box` per joint, into ``lo, hi`` [rad/s] and the float-coded
    ``lo_src, hi_src`` (:class:`~qpik.bounds.BoundSource`) and ``relaxed`` (0/1).

    ``lim`` (6, n): ``q_min, q_max`` [rad], ``v_max`` [rad/s], ``a_max`` [rad/s²], ``j_max``
    [rad/s³], and the pressed margin of :func:`progress_ratio_kernel` [rad]. ``a_prev`` of
    length 0 means zero previous acceleration; ``use_jerk`` (False when there is no ``j_max``)
    adds the jerk-aware viability bounds and the jerk interval of :mod:`qpik.bounds`.
    The operations and their order are those of the numpy version, but for the iteration of the
    jerk-aware position bound, which stops per joint here (all joints at once there): the two
    differ by less than its stopping tolerance, ``1e-14 max(1, |v|)``.
    """
    for i in range(q.shape[0]):
        q_min, q_max, vmax, amax = lim[0, i], lim[1, i], lim[2, i], lim[3, i]
        acc_lo = v_prev[i] - amax * dt
        acc_hi = v_prev[i] + amax * dt
        up = braking_velocity_scalar(q_max - q[i], amax, dt)
        down = braking_velocity_scalar(q[i] - q_min, amax, dt)
        slack = OUTSIDE_SLACK * max(1.0, abs(q[i]))  # rounding: see qpik.bounds.joint_box
        above = q[i] > q_max + slack
        below = q[i] < q_min - slack
        pos_hi = -min(down, vmax) if above else up
        pos_lo = min(up, vmax) if below else -down
        if below:
            pos_hi = pos_lo
        if above:
            pos_lo = pos_hi
        vel_lo = _clip(-vmax, acc_lo, acc_hi)
        vel_hi = _clip(vmax, acc_lo, acc_hi)
        s_lo = _VEL if vel_lo > acc_lo else _ACC
        s_hi = _VEL if vel_hi < acc_hi else _ACC
        b_lo = _clip(pos_lo, vel_lo, vel_hi)
        b_hi = _clip(pos_hi, vel_lo, vel_hi)
        if b_lo > vel_lo:
            s_lo = _POS
        if b_hi < vel_hi:
            s_hi = _POS
        r = 0.0
        if use_jerk:
            a0 = a_prev[i] if a_prev.shape[0] > 0 else 0.0
            jmax = lim[4, i]
            jerk_lo = v_prev[i] + (a0 - jmax * dt) * dt
            jerk_hi = v_prev[i] + (a0 + jmax * dt) * dt
            # jerk-aware viability, ranked with the position bound (qpik.bounds module doc)
            via_hi = v_prev[i] + dt * braking_velocity_scalar(max(vmax - v_prev[i], 0.0), jmax, dt)
            via_lo = v_prev[i] - dt * braking_velocity_scalar(max(vmax + v_prev[i], 0.0), jmax, dt)
            search_lo, search_hi = max(b_lo, jerk_lo), min(b_hi, jerk_hi)
            if search_lo > search_hi:
                search_lo, search_hi = b_lo, b_hi
            if not (above or below):
                up_j = jerk_position_bound_scalar(
                    v_prev[i], search_lo, search_hi, q_max - q[i], amax, jmax, dt
                )
                down_j = -jerk_position_bound_scalar(
                    -v_prev[i], -search_hi, -search_lo, q[i] - q_min, amax, jmax, dt
                )
                via_hi, via_lo = min(via_hi, up_j), max(via_lo, down_j)
            else:
                via_hi, via_lo = np.inf, -np.inf
            new_hi = _clip(via_hi, b_lo, b_hi)
            new_lo = _clip(via_lo, b_lo, new_hi)
            if new_hi < b_hi:
                s_hi = _POS
            if new_lo > b_lo:
                s_lo = _POS
            b_lo, b_hi = new_lo, new_hi
            # relaxed: missed by more than the rounding of the bounds (as qpik.bounds)
            tol = 1e-12 * max(1.0, abs(v_prev[i])) + 16.0 * _EPS * max(1.0, abs(q[i])) / dt
            if jerk_hi < b_lo - tol or jerk_lo > b_hi + tol:
                r = 1.0
            new_lo = _clip(jerk_lo, b_lo, b_hi)
            new_hi = _clip(jerk_hi, b_lo, b_hi)
            if new_lo > b_lo:
                s_lo = _JERK
            if new_hi < b_hi:
                s_hi = _JERK
            b_lo, b_hi = new_lo, new_hi
        lo[i], hi[i], lo_src[i], hi_src[i], relaxed[i] = b_lo, b_hi, s_lo, s_hi, r


@_jit()
def weighted_qp_kernel(J, u, z, damping, P, c):
    r"""The scaled weighted QP of :func:`qpik.qp.weighted_qp` (``W = I``, no rows):
    ``P = (JᵀJ + λ² I)/κ``, ``c = (−Jᵀu − λ² z)/κ``, ``κ = ‖J‖_F² + λ²`` (1 if 0) [m²].
    """
    n = J.shape[1]
    lam2 = damping * damping
    kappa = lam2
    for i in range(3):
        for j in range(n):
            kappa += J[i, j] * J[i, j]
    if not kappa > 0.0:
        kappa = 1.0
    for j in range(n):
        for k in range(j, n):
            s = J[0, j] * J[0, k] + J[1, j] * J[1, k] + J[2, j] * J[2, k]
            if j == k:
                s += lam2
            P[j, k] = s / kappa
            P[k, j] = s / kappa
        c[j] = (-(J[0, j] * u[0] + J[1, j] * u[1] + J[2, j] * u[2]) - lam2 * z[j]) / kappa
    return kappa


@_jit()
def progress_ratio_kernel(J, u, q, lim):
    r""":func:`qpik.controller.task_progress_ratio`:
    ``ρ = ‖P Jᵀu‖ / (‖J‖_F ‖u‖)``, joints pressed against a position limit zeroed (``lim[5]``
    is the margin ``min(a_max dt², PRESSED_TOL)`` [rad]).
    """
    nu = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    if nu == 0.0:
        return 1.0
    nj2 = 0.0
    g2 = 0.0
    for j in range(J.shape[1]):
        nj2 += J[0, j] * J[0, j] + J[1, j] * J[1, j] + J[2, j] * J[2, j]
        g = J[0, j] * u[0] + J[1, j] * u[1] + J[2, j] * u[2]
        pressed = (g > 0.0 and q[j] >= lim[1, j] - lim[5, j]) or (
            g < 0.0 and q[j] <= lim[0, j] + lim[5, j]
        )
        if not pressed:
            g2 += g * g
    nj = np.sqrt(nj2)
    if nj == 0.0:
        return 0.0
    return np.sqrt(g2) / (nj * nu)


@_jit()
def _all_finite(x):
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return True


@_jit()
def workspace_views(ws):
    """Views of the persistent buffer ``ws`` (layout of :func:`workspace_size`)."""
    n = int(ws[0])
    o = 3
    params = ws[o : o + 5 * n + 33]
    o += 5 * n + 33
    kin = ws[o : o + 3 + 13 * n]
    o += 3 + 13 * n
    lim = ws[o : o + 6 * n].reshape((6, n))
    o += 6 * n
    z = ws[o : o + n]
    o += n
    P = ws[o : o + n * n].reshape((n, n))
    o += n * n
    c = ws[o : o + n]
    o += n
    lo = ws[o : o + n]
    o += n
    hi = ws[o : o + n]
    o += n
    px = ws[o : o + n * (n + 1) // 2]
    return params, kin, lim, z, P, c, lo, hi, px


@_jit()
def workspace_solution(ws):
    """The solver-solution slot ``xs`` (n,) of ``ws`` (daqp writes it; ``lam`` (n,) follows)."""
    n = int(ws[0])
    end = workspace_size_kernel(n)
    return ws[end - 2 * n : end - n]


@_jit()
def workspace_size_kernel(n):
    """Length of the persistent buffer: header ``[n, dt, use_jerk]``, chain parameters, the
    kinematics buffer, limits (6, n), ``z``, ``P`` (n, n), ``c``, ``lo``, ``hi``, the upper
    triangle of ``P`` column by column ``px`` (osqp's CSC values), ``xs``, ``lam``."""
    return 3 + (5 * n + 33) + (3 + 13 * n) + 6 * n + n + n * n + 5 * n + n * (n + 1) // 2


@_jit()
def out_views(out, n):
    """Views of a step's result buffer ``out`` (length ``7 n + 6``): ``v, x, lo, hi, lo_src,
    hi_src, relaxed, active`` and the scalars ``[w, ratio, κ]``."""
    return (
        out[0:n],
        out[n : n + 3],
        out[n + 3 : 2 * n + 3],
        out[2 * n + 3 : 3 * n + 3],
        out[3 * n + 3 : 4 * n + 3],
        out[4 * n + 3 : 5 * n + 3],
        out[5 * n + 3 : 6 * n + 3],
        out[6 * n + 3 : 7 * n + 3],
        out[7 * n + 3 : 7 * n + 6],
    )


@_entry(_BUILD_SIG)
def qp_build_kernel(q, v_prev, u, z, a_prev, damping, gain, ws, out):
    """Step 1 of the module doc: inputs checked (lengths, finite, ``damping`` [m] and ``gain``
    finite and ``>= 0``), kinematics, ``z``, box, QP; returns :data:`OK` or :data:`BAD_INPUT`
    (then nothing is written).

    ``z`` and ``a_prev`` of length 0 mean ``z = gain ∇w`` and ``a_prev = 0``.
    """
    n = int(ws[0])
    dt = ws[1]
    use_jerk = ws[2] != 0.0
    if not (0.0 <= damping < np.inf and 0.0 <= gain < np.inf):
        return BAD_INPUT
    if q.shape[0] != n or v_prev.shape[0] != n or u.shape[0] != 3:
        return BAD_INPUT
    if (z.shape[0] != n and z.shape[0] != 0) or (a_prev.shape[0] != n and a_prev.shape[0] != 0):
        return BAD_INPUT
    if not (_all_finite(q) and _all_finite(v_prev) and _all_finite(u)):
        return BAD_INPUT
    if not (_all_finite(z) and _all_finite(a_prev)):
        return BAD_INPUT
    params, kin, lim, zz, P, c, lo_s, hi_s, px = workspace_views(ws)
    d, a, ca, sa, offset, modified, base, tool = unpack_params(params, n)
    x, J, grad, axes, points, basis = unpack_buffer(kin, n)
    _v, x_out, lo, hi, lo_src, hi_src, relaxed, _active, scal = out_views(out, n)
    w = fk_jac_grad(q, d, a, ca, sa, offset, modified, base, tool, x, J, grad, axes, points, basis)
    for i in range(n):
        zz[i] = gain * grad[i] if z.shape[0] == 0 else z[i]
    x_out[0], x_out[1], x_out[2] = x[0], x[1], x[2]
    joint_box_kernel(q, v_prev, a_prev, dt, use_jerk, lim, lo, hi, lo_src, hi_src, relaxed)
    for i in range(n):
        lo_s[i] = lo[i]
        hi_s[i] = hi[i]
    scal[0] = w
    scal[1] = progress_ratio_kernel(J, u, q, lim)
    scal[2] = weighted_qp_kernel(J, u, zz, damping, P, c)
    k = 0
    for j in range(n):
        for i in range(j + 1):
            px[k] = P[i, j]
            k += 1
    return OK


@_entry(_FINISH_SIG)
def qp_finish_kernel(xs, found, out, n):
    """Steps 3 of the module doc on the solver's point ``xs`` (n,): a status index or
    :data:`SOLVER_FAILED` (``found`` False, non-finite, wrong length or outside the box)."""
    v, _x, lo, hi, _lo_src, _hi_src, _relaxed, active, scal = out_views(out, n)
    if not found or xs.shape[0] != n or not _all_finite(xs):
        return SOLVER_FAILED
    for i in range(n):
        if xs[i] < lo[i] - BOX_VIOLATION_TOL or xs[i] > hi[i] + BOX_VIOLATION_TOL:
            return SOLVER_FAILED
    any_active = False
    for i in range(n):
        vi = min(max(xs[i], lo[i]), hi[i])
        v[i] = vi
        act = vi <= lo[i] + ACTIVE_TOL or vi >= hi[i] - ACTIVE_TOL
        active[i] = 1.0 if act else 0.0
        any_active = any_active or act
    if scal[1] < UNREACHABLE_RATIO:
        return 2
    return 1 if any_active else 0


@_entry(_DLS_SIG)
def dls_hot_kernel(q, v_prev, u, z, damping, gain, ws, out):
    """The closed-form step of :class:`~qpik.controller.DLSController`: checks, kinematics,
    ``z``, :func:`qpik._kernels.dls_kernel`, the progress ratio. Returns a status index,
    :data:`BAD_INPUT` or :data:`SOLVER_FAILED` (a non-finite step: ``λ = 0`` at a singularity,
    left to the general path's minimum-norm solve)."""
    n = int(ws[0])
    if not (0.0 <= damping < np.inf and 0.0 <= gain < np.inf):
        return BAD_INPUT
    if q.shape[0] != n or v_prev.shape[0] != n or u.shape[0] != 3:
        return BAD_INPUT
    if z.shape[0] != n and z.shape[0] != 0:
        return BAD_INPUT
    if not (_all_finite(q) and _all_finite(v_prev) and _all_finite(u) and _all_finite(z)):
        return BAD_INPUT
    params, kin, lim, zz, _P, _c, _lo, _hi, _px = workspace_views(ws)
    d, a, ca, sa, offset, modified, base, tool = unpack_params(params, n)
    x, J, grad, axes, points, basis = unpack_buffer(kin, n)
    v, x_out = out[0:n], out[n : n + 3]
    scal = out[7 * n + 3 : 7 * n + 6]
    w = fk_jac_grad(q, d, a, ca, sa, offset, modified, base, tool, x, J, grad, axes, points, basis)
    for i in range(n):
        zz[i] = gain * grad[i] if z.shape[0] == 0 else z[i]
    dls_kernel(J, u, damping, zz, v)
    if not _all_finite(v):
        return SOLVER_FAILED
    x_out[0], x_out[1], x_out[2] = x[0], x[1], x[2]
    scal[0] = w
    scal[1] = progress_ratio_kernel(J, u, q, lim)
    return 2 if scal[1] < UNREACHABLE_RATIO else 0


@functools.cache
def plain_kernels() -> SimpleNamespace:
    """The kernels of this module (and those of :mod:`qpik._kernels` they call) as plain Python,
    for the tests that compare them with the compiled ones (see
    :func:`qpik._kernels.plain_kernels`)."""
    namespace = {**globals(), **vars(_kernels.plain_kernels())}
    mine = {k: v.py_func for k, v in globals().items() if hasattr(v, "py_func")}
    for name, fn in mine.items():
        namespace[name] = FunctionType(fn.__code__, namespace, name, fn.__defaults__)
    return SimpleNamespace(**{name: namespace[name] for name in mine})


# =========================================================================== daqp, directly
class _Problem(ctypes.Structure):
    """``DAQPProblem`` (``csrc/include/types.h`` of daqp 0.11)."""

    _fields_ = [
        ("n", ctypes.c_int),
        ("m", ctypes.c_int),
        ("ms", ctypes.c_int),
        ("H", ctypes.c_void_p),
        ("f", ctypes.c_void_p),
        ("A", ctypes.c_void_p),
        ("bupper", ctypes.c_void_p),
        ("blower", ctypes.c_void_p),
        ("sense", ctypes.c_void_p),
        ("break_points", ctypes.c_void_p),
        ("nh", ctypes.c_int),
        ("problem_type", ctypes.c_int),
    ]


class _Settings(ctypes.Structure):
    """``DAQPSettings`` (daqp 0.11); the names are those of ``daqp.Model.settings``."""

    _fields_ = [
        ("primal_tol", ctypes.c_double),
        ("dual_tol", ctypes.c_double),
        ("zero_tol", ctypes.c_double),
        ("pivot_tol", ctypes.c_double),
        ("progress_tol", ctypes.c_double),
        ("cycle_tol", ctypes.c_int),
        ("iter_limit", ctypes.c_int),
        ("fval_bound", ctypes.c_double),
        ("eps_prox", ctypes.c_double),
        ("eta_prox", ctypes.c_double),
        ("rho_soft", ctypes.c_double),
        ("rel_subopt", ctypes.c_double),
        ("abs_subopt", ctypes.c_double),
        ("sing_tol", ctypes.c_double),
        ("refactor_tol", ctypes.c_double),
        ("time_limit", ctypes.c_double),
        ("w_soft", ctypes.c_double),
        ("eq_reduction", ctypes.c_int),
        ("presolve", ctypes.c_int),
    ]


_P = ctypes.c_void_p
_I = ctypes.c_int


class _Workspace(ctypes.Structure):
    """``DAQPWorkspace`` (daqp 0.11), opaque here but for ``sense`` and ``settings``."""

    _fields_ = [
        *[(nm, _P) for nm in ("qp",)],
        *[(nm, _I) for nm in ("n", "m", "ms")],
        *[(nm, _P) for nm in ("M", "dupper", "dlower", "Rinv", "v", "sense", "scaling")],
        *[(nm, _P) for nm in ("RinvD", "x", "xold", "lam", "lam_star", "u")],
        ("fval", ctypes.c_double),
        *[(nm, _P) for nm in ("L", "D", "xldl", "zldl")],
        ("reuse_ind", _I),
        ("WS", _P),
        *[(nm, _I) for nm in ("n_active", "iterations", "sing_ind")],
        ("prox_mask", _P),
        ("n_prox", _I),
        ("soft_slack", ctypes.c_double),
        ("settings", ctypes.POINTER(_Settings)),
        ("bnb", _P),
        ("outer_iter", _I),
        *[(nm, _P) for nm in ("hierarchy", "avi", "eq", "timer", "Mu")],
        *[(nm, _P) for nm in ("rho_ls", "rho_us", "w_ls", "w_us")],
        ("state", _I),
    ]


class _Result(ctypes.Structure):
    """``DAQPResult`` (daqp 0.11, ``api.h``)."""

    _fields_ = [
        ("x", _P),
        ("lam", _P),
        ("fval", ctypes.c_double),
        ("soft_slack", ctypes.c_double),
        ("exitflag", _I),
        ("iter", _I),
        ("nodes", _I),
        ("solve_time", ctypes.c_double),
        ("setup_time", ctypes.c_double),
    ]


_UPDATE_RINV, _UPDATE_V, _UPDATE_D, _UPDATE_SENSE = 1, 4, 8, 16
#: what ``daqp.Model.update(H=, f=, bupper=, blower=)`` asks for after a first solve
DAQP_UPDATE_MASK = _UPDATE_RINV | _UPDATE_V | _UPDATE_D | _UPDATE_SENSE
_DAQP_FUNCTIONS = (
    "allocate_daqp_settings",
    "setup_daqp_main",
    "daqp_update_ldp",
    "daqp_solve",
    "free_daqp_workspace",
    "free_daqp_ldp",
)


@functools.cache
def daqp_library() -> Any:
    """``ctypes`` handle on daqp's extension module if its C layout is the one mirrored here
    (:data:`DAQP_ABI_VERSIONS`) and numba can call into it, else ``None``.

    The kernels call ``daqp_update_ldp`` and ``daqp_solve`` through the LLVM symbols
    ``qpik_daqp_update_ldp`` / ``qpik_daqp_solve``, registered here (nothing is made global).
    """
    if not HAVE_NUMBA:
        return None
    try:
        import daqp

        version = importlib.metadata.version("daqp")
    except (ImportError, importlib.metadata.PackageNotFoundError):
        return None
    if version not in DAQP_ABI_VERSIONS:
        return None
    try:
        lib = ctypes.CDLL(daqp.__file__)
        for name in _DAQP_FUNCTIONS:
            getattr(lib, name)
    except (OSError, AttributeError):
        return None
    import llvmlite.binding as llvm

    for name in ("daqp_update_ldp", "daqp_solve"):
        llvm.add_symbol(f"qpik_{name}", ctypes.cast(getattr(lib, name), ctypes.c_void_p).value)
    lib.allocate_daqp_settings.argtypes = [_P]
    lib.setup_daqp_main.argtypes = [_P, _P, _P, _I]
    lib.setup_daqp_main.restype = _I
    lib.daqp_update_ldp.argtypes = [_I, _P, _P]
    lib.daqp_update_ldp.restype = _I
    lib.daqp_solve.argtypes = [_P, _P]
    lib.free_daqp_workspace.argtypes = [_P]
    lib.free_daqp_ldp.argtypes = [_P]
    return lib


if HAVE_NUMBA:
    from numba import types as _nbt

    _c_update_ldp = _nbt.ExternalFunction(
        "qpik_daqp_update_ldp", _nbt.int32(_nbt.int32, _nbt.intp, _nbt.intp)
    )
    _c_solve = _nbt.ExternalFunction("qpik_daqp_solve", _nbt.void(_nbt.intp, _nbt.intp))
else:  # pragma: no cover - the direct path is never used without numba
    _c_update_ldp = _c_solve = None


def _qp_daqp_kernel(q, v_prev, u, z, a_prev, damping, gain, ws, out, handles):
    """The whole step with daqp: :func:`qp_build_kernel`, then ``daqp_update_ldp`` and
    ``daqp_solve`` on the workspace of :class:`DaqpDirect` (whose problem points at ``P, c,
    lo, hi`` of ``ws`` and whose solution is ``xs``), then :func:`qp_finish_kernel`.

    ``handles`` (16,) int64: ``[workspace, problem, result, update mask]`` addresses, then the
    ``DAQPResult`` struct (64 bytes; its exit flag is the int32 at byte 32 of it).
    """
    code = qp_build_kernel(q, v_prev, u, z, a_prev, damping, gain, ws, out)
    if code != OK:
        return code
    if _c_update_ldp(np.int32(handles[3]), handles[0], handles[1]) < 0:
        return SOLVER_FAILED
    _c_solve(handles[2], handles[0])
    if handles.view(np.int32)[2 * 8 + 8] < 1:
        return SOLVER_FAILED
    return qp_finish_kernel(workspace_solution(ws), True, out, int(ws[0]))


def _compile_daqp_kernel() -> Any:
    """:func:`_qp_daqp_kernel` compiled, only when daqp's C layout is known (its symbols must
    exist to link it); ``None`` otherwise or if it does not compile (then daqp.Model is used)."""
    if daqp_library() is None:
        return None
    before = len(COMPILE_ERRORS)
    kernel = _entry(_DAQP_SIG)(_qp_daqp_kernel)
    if len(COMPILE_ERRORS) > before:  # not fatal: the hot path uses daqp.Model instead
        del COMPILE_ERRORS[before:]
        return None
    return kernel


qp_daqp_kernel = _compile_daqp_kernel()


class DaqpDirect:
    """A daqp workspace driven from the kernels (module doc, step 2).

    The ``DAQPProblem`` points at ``P, c, hi, lo`` of the hot path's persistent buffer and the
    ``DAQPResult`` at its ``xs``, so a step copies nothing. ``settings`` are daqp's (those of
    ``daqp.Model.settings``), applied before the setup as ``daqp.Model`` does. Updates use
    :data:`DAQP_UPDATE_MASK` with the problem's ``sense`` pointing at the workspace's own, which
    is what ``daqp.Model.update`` does after a solve (the working set carries over).

    Parameters
    ----------
    ws : array
        The hot path's persistent buffer (:func:`workspace_views`); it must outlive this object.
    settings : dict
        daqp settings by name (:data:`SETTINGS_NAMES`).
    """

    #: the settings this binding may write (no soft-constraint weights: they need a refresh)
    SETTINGS_NAMES = (
        "primal_tol",
        "dual_tol",
        "zero_tol",
        "pivot_tol",
        "progress_tol",
        "cycle_tol",
        "iter_limit",
        "fval_bound",
        "eps_prox",
        "eta_prox",
        "sing_tol",
        "refactor_tol",
        "time_limit",
    )

    def __init__(self, ws: np.ndarray, settings: dict[str, Any]) -> None:
        lib = daqp_library()
        if lib is None or qp_daqp_kernel is None:
            raise RuntimeError("daqp's C layout is not one qpik mirrors")
        unknown = set(settings) - set(self.SETTINGS_NAMES)
        if unknown:
            raise ValueError(f"daqp settings not supported by the direct path: {sorted(unknown)}")
        self._lib = lib
        self._ws = ws
        self.settings = dict(settings)
        n = int(ws[0])
        self.n = n
        _, _, _, _, P, c, lo, hi, _ = workspace_views(ws)
        xs = workspace_solution(ws)
        self._sense = np.zeros(n, dtype=np.intc)
        self._problem = _Problem(
            n, n, n, P.ctypes.data, c.ctypes.data, None, hi.ctypes.data, lo.ctypes.data
        )
        self._problem.sense = self._sense.ctypes.data
        self._work = _Workspace()
        self._setup_time = ctypes.c_double()
        # [workspace, problem, result, mask, pad x4, DAQPResult (8 words)]
        self.handles = np.zeros(16, dtype=np.int64)
        self.handles[0] = ctypes.addressof(self._work)
        self.handles[1] = ctypes.addressof(self._problem)
        self.handles[2] = self.handles.ctypes.data + 8 * 8
        self.handles[3] = DAQP_UPDATE_MASK
        self.handles[8] = xs.ctypes.data  # DAQPResult.x
        self.handles[9] = xs.ctypes.data + 8 * n  # DAQPResult.lam (the n slots after xs)
        self._live = False
        self.reset()

    def reset(self) -> None:
        """Free the workspace and set it up again (a cold start, like a new ``daqp.Model``)."""
        self.close()
        lib, work = self._lib, ctypes.byref(self._work)
        ctypes.memset(work, 0, ctypes.sizeof(self._work))
        lib.allocate_daqp_settings(work)
        s = self._work.settings.contents
        for name, value in self.settings.items():
            setattr(s, name, value)
        _, _, _, _, P, c, lo, hi, _ = workspace_views(self._ws)
        P[...] = np.eye(self.n)  # any well-posed problem: every step overwrites it
        c[...] = 0.0
        lo[...], hi[...] = -1.0, 1.0
        self._problem.sense = self._sense.ctypes.data
        flag = lib.setup_daqp_main(
            ctypes.byref(self._problem), work, ctypes.byref(self._setup_time), 0
        )
        if flag < 0:  # pragma: no cover - an identity QP with a box cannot fail
            raise RuntimeError(f"daqp setup failed with exit flag {flag}")
        self._problem.sense = self._work.sense
        self._live = True

    def close(self) -> None:
        """Free daqp's allocations (idempotent)."""
        if getattr(self, "_live", False):
            self._lib.free_daqp_workspace(ctypes.byref(self._work))
            self._lib.free_daqp_ldp(ctypes.byref(self._work))
            self._live = False

    def __del__(self) -> None:
        self.close()


# =========================================================================== solver adapters
class _DaqpModel:
    """``daqp.Model`` on the kernel's buffers (when :class:`DaqpDirect` is not available)."""

    def __init__(self, general: DaqpSolver, n: int) -> None:
        self._daqp = general._daqp
        self.settings = dict(general.settings)
        self.n = n
        self._model: Any = None

    def reset(self) -> None:
        self._model = None

    def solve(self, P: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Any:
        if self._model is None:
            model = self._daqp.Model()
            if model.setup(P, c, np.zeros((0, self.n)), hi, lo)[0] < 0:
                return None
            settings = model.settings
            settings.update(self.settings)
            model.settings = settings
            self._model = model
        else:
            self._model.update(H=P, f=c, bupper=hi, blower=lo)
        x, _fval, exitflag, _info = self._model.solve()
        return x if exitflag >= 1 else None


class _Proxqp:
    """A persistent ``proxqp.dense.QP`` with box constraints, as :class:`ProxqpSolver`."""

    def __init__(self, general: ProxqpSolver, n: int) -> None:
        self._proxqp = general._proxqp
        self.options = dict(general.options)
        self.n = n
        self._qp: Any = None
        self._solved = general._proxqp.QPSolverOutput.PROXQP_SOLVED

    def reset(self) -> None:
        self._qp = None

    def solve(self, P: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Any:
        if self._qp is None:
            qp = self._proxqp.dense.QP(self.n, 0, 0, True)
            qp.settings.eps_abs = self.options.get("eps_abs", 1e-14)
            qp.settings.eps_rel = self.options.get("eps_rel", 0.0)
            qp.settings.verbose = False
            qp.settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.init(P, c, None, None, None, None, None, lo, hi)
            self._qp = qp
        else:
            self._qp.update(H=P, g=c, l_box=lo, u_box=hi)
        self._qp.solve()
        results = self._qp.results
        return results.x if results.info.status == self._solved else None


class _Osqp:
    """A set-up ``osqp.OSQP`` (``A = I``) updated in place, as :class:`OsqpSolver`; the CSC
    values of ``P``'s upper triangle come from the kernel (``px``)."""

    def __init__(self, general: OsqpSolver, n: int, px: np.ndarray) -> None:
        self._osqp = general._osqp
        self._sparse = general._sparse
        self.options = dict(general.options)
        self.n = n
        self._px = px
        self._solver: Any = None

    def reset(self) -> None:
        self._solver = None

    def solve(self, P: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Any:
        if self._solver is None:
            sp = self._sparse
            solver = self._osqp.OSQP()
            solver.setup(
                P=sp.csc_matrix(np.triu(np.ones((self.n, self.n)))),
                q=c,
                A=sp.identity(self.n, format="csc"),
                l=lo,
                u=hi,
                **self.options,
            )
            self._solver = solver._solver  # the compiled solver: no per-call Python wrapping
            self._keep = solver
        else:
            self._solver.update_data_vec(q=c, l=lo, u=hi)
        self._solver.update_data_mat(P_x=self._px, P_i=None, A_x=None, A_i=None)
        self._solver.solve()
        info = self._solver.info
        status = str(info.status).lower()
        if "solved" not in status or "inaccurate" in status:
            return None
        return self._solver.solution.x


# =========================================================================== results
class HotStepResult(StepResult):
    """A :class:`~qpik.controller.StepResult` from the hot path.

    ``v`` is a view of the step's buffer (layout of :func:`out_views`); ``x``, ``w``, ``box``
    and ``active`` are built from that buffer on first access and then kept, so that a step
    allocates one array. ``scale`` is 1, ``message`` empty; fields that a later version of
    :class:`StepResult` adds with a default read as that default.
    """

    scale = 1.0
    _bounded = True  # the QP's box (False: the closed form's unbounded box)

    def __getattr__(self, name: str) -> Any:
        d = self.__dict__
        v = d.get("v")
        out = None if v is None else v.base
        if out is None:  # not a lazily built instance (e.g. ``dataclasses.replace``)
            raise AttributeError(name)
        n = v.shape[0]
        if name == "x":
            value = out[n : n + 3]
        elif name == "w":
            value = float(out[7 * n + 3])
        elif name == "box":
            if self._bounded:
                value = JointBox(
                    out[n + 3 : 2 * n + 3],
                    out[2 * n + 3 : 3 * n + 3],
                    out[3 * n + 3 : 4 * n + 3].astype(np.int8),
                    out[4 * n + 3 : 5 * n + 3].astype(np.int8),
                    out[5 * n + 3 : 6 * n + 3] != 0.0,
                )
            else:
                value = JointBox.unbounded(n)
        elif name == "active":
            value = out[6 * n + 3 : 7 * n + 3] != 0.0 if self._bounded else np.zeros(n, bool)
        else:
            field = type(self).__dataclass_fields__.get(name)  # type: ignore[attr-defined]
            if field is None or field.default is field.default_factory:  # no default: a bug
                raise AttributeError(name)
            value = field.default
        d[name] = value
        return value


class _DLSStepResult(HotStepResult):
    _bounded = False


_new = object.__new__
_UNREACHABLE = StepStatus.UNREACHABLE


def _result(cls: type, out: np.ndarray, n: int, code: int, t0: float) -> HotStepResult:
    res = _new(cls)
    d = res.__dict__
    d["v"] = out[:n]
    d["status"] = status = _STATUSES[code]
    if status is _UNREACHABLE:
        d["unreachable"] = True
    d["solve_time"] = time.perf_counter() - t0
    return res


# =========================================================================== the hot paths
class _HotBase:
    def __init__(self, controller: Any) -> None:
        robot, cfg, limits = controller.robot, controller.config, controller.limits
        n = robot.n
        self.controller = controller
        self.limits = limits
        self.n = n
        self.damping = float(cfg.damping)
        self.gain = float(cfg.nullspace_gain)
        self.out_size = 7 * n + 6
        ws = np.zeros(workspace_size_kernel.py_func(n))
        ws[0], ws[1] = n, cfg.dt
        use_jerk = bool(getattr(cfg, "use_jerk", False)) and limits.j_max is not None
        ws[2] = 1.0 if use_jerk else 0.0
        params, _kin, lim, *_ = workspace_views.py_func(ws)
        params[:] = _kernels.DHArrays.from_chain(robot).packed()
        lim[0], lim[1], lim[2], lim[3] = limits.q_min, limits.q_max, limits.v_max, limits.a_max
        lim[4] = limits.j_max if limits.j_max is not None else np.inf
        lim[5] = np.minimum(limits.a_max * cfg.dt * cfg.dt, PRESSED_TOL)
        self.ws = ws


class QPHotPath(_HotBase):
    """The fused step of :class:`~qpik.controller.QPController` (module doc).

    Built by :func:`qp_hot_path`; :meth:`step` returns ``None`` whenever the general path has
    to run the step instead.
    """

    def __init__(self, controller: Any, make_solver: Callable[[QPHotPath], Any]) -> None:
        super().__init__(controller)
        self.general_solver = controller.solver
        _, _, _, _, self._P, self._c, self._lo, self._hi, self._px = workspace_views.py_func(
            self.ws
        )
        self.solver = make_solver(self)
        self._direct = isinstance(self.solver, DaqpDirect)
        self._handles = self.solver.handles if self._direct else None

    @property
    def backend(self) -> str:
        """``"daqp-direct"``, ``"daqp-model"``, ``"proxqp"`` or ``"osqp"``."""
        if self._direct:
            return "daqp-direct"
        return {_DaqpModel: "daqp-model", _Proxqp: "proxqp", _Osqp: "osqp"}[type(self.solver)]

    def reset(self) -> None:
        """Forget the solver's workspace and warm start."""
        self.solver.reset()

    def step(
        self,
        q: object,
        v_prev: object,
        u: object,
        z: object,
        a_prev: object,
        damping: object,
        nullspace_gain: object,
    ) -> HotStepResult | None:
        """One step (arguments as :meth:`QPController.step`), or ``None``.

        The arguments are checked by the kernels' signatures (C-contiguous float64 vectors,
        anything else raises ``TypeError`` there) and by the kernels (lengths, finite values).
        """
        t0 = time.perf_counter()
        ctrl = self.controller
        if ctrl.solver is not self.general_solver or ctrl.limits is not self.limits:
            return None
        out = np.empty(self.out_size)
        n = self.n
        z = _EMPTY if z is None else z
        a_prev = _EMPTY if a_prev is None else a_prev
        lam = self.damping if damping is None else damping
        k = self.gain if nullspace_gain is None else nullspace_gain
        try:
            if self._handles is not None:
                code = qp_daqp_kernel(q, v_prev, u, z, a_prev, lam, k, self.ws, out, self._handles)
            else:
                code = qp_build_kernel(q, v_prev, u, z, a_prev, lam, k, self.ws, out)
                if code == OK:
                    try:
                        xs = self.solver.solve(self._P, self._c, self._lo, self._hi)
                    except Exception:  # a solver fault: the general path decides (fallback)
                        xs = None
                    code = (
                        SOLVER_FAILED
                        if xs is None
                        else qp_finish_kernel(np.ascontiguousarray(xs, dtype=float), True, out, n)
                    )
        except TypeError:  # an argument the compiled signature does not take (list, read-only...)
            return None
        if code < 0:
            if code == SOLVER_FAILED:
                self.solver.reset()
            return None
        res = _new(HotStepResult)  # _result inlined: this is the hot path
        d = res.__dict__
        d["v"] = out[:n]
        d["status"] = status = _STATUSES[code]
        if status is _UNREACHABLE:
            d["unreachable"] = True
        d["solve_time"] = time.perf_counter() - t0
        return res


class DLSHotPath(_HotBase):
    """The closed-form step of :class:`~qpik.controller.DLSController` in one kernel."""

    def step(
        self,
        q: object,
        v_prev: object,
        u: object,
        z: object,
        a_prev: object,
        damping: object,
        nullspace_gain: object,
    ) -> HotStepResult | None:
        """One step (arguments as :meth:`DLSController.step`), or ``None``."""
        t0 = time.perf_counter()
        if self.controller.limits is not self.limits:
            return None
        out = np.empty(self.out_size)
        z = _EMPTY if z is None else z
        lam = self.damping if damping is None else damping
        k = self.gain if nullspace_gain is None else nullspace_gain
        try:
            code = dls_hot_kernel(q, v_prev, u, z, lam, k, self.ws, out)
        except TypeError:
            return None
        if code < 0:
            return None
        return _result(_DLSStepResult, out, self.n, code, t0)


FAST_SOLVERS = ("daqp", "proxqp", "osqp")


def _usable(controller: Any) -> bool:
    if COMPILE_ERRORS and not _warned:
        _warn_compile_errors()
    return HAVE_NUMBA and ENABLED and not COMPILE_ERRORS and isinstance(controller.robot, DHChain)


_warned = False


def _warn_compile_errors() -> None:
    global _warned
    _warned = True
    warnings.warn(
        "qpik's compiled hot path is off (the controllers use the numpy path): "
        + "; ".join(COMPILE_ERRORS),
        RuntimeWarning,
        stacklevel=3,
    )


@functools.cache
def _direct_verified() -> bool:
    """Whether :class:`DaqpDirect` reproduces ``daqp.Model`` on a few box QPs (checked once per
    process, bitwise, with the controllers' daqp settings), bound-active ones included."""
    if qp_daqp_kernel is None:
        return False
    import daqp

    rng = np.random.default_rng(0)
    n = 5
    ws = np.zeros(workspace_size_kernel.py_func(n))
    ws[0] = n
    settings = dict(ACCURATE_OPTIONS["daqp"])
    direct = DaqpDirect(ws, settings)
    _, _, _, _, P, c, lo, hi, _ = workspace_views.py_func(ws)
    xs = workspace_solution.py_func(ws)
    lib = daqp_library()
    model = None
    for _ in range(4):
        a = rng.normal(size=(3, n))
        Pk = a.T @ a + 0.1 * np.eye(n)
        ck = rng.normal(size=n)
        lok, hik = -np.abs(rng.normal(size=n)) * 0.3, np.abs(rng.normal(size=n)) * 0.3
        P[...], c[...], lo[...], hi[...] = Pk, ck, lok, hik
        h = direct.handles
        if lib.daqp_update_ldp(int(h[3]), int(h[0]), int(h[1])) < 0:
            return False
        lib.daqp_solve(int(h[2]), int(h[0]))
        flag = int(h.view(np.int32)[24])
        if model is None:
            model = daqp.Model()
            model.setup(Pk, ck, np.zeros((0, n)), hik, lok)
            s = model.settings
            s.update(settings)
            model.settings = s
        else:
            model.update(H=Pk, f=ck, bupper=hik, blower=lok)
        x_ref, _f, flag_ref, _i = model.solve()
        if flag != flag_ref or not np.allclose(xs, x_ref, rtol=0.0, atol=1e-12):
            return False
    direct.close()
    return True


def qp_hot_path(controller: Any) -> QPHotPath | None:
    """The hot path for ``controller`` (a QPController) if its configuration is the common one
    (module doc), else ``None``."""
    cfg = controller.config
    if not _usable(controller) or cfg.priority != "weighted" or not cfg.fast_path:
        return None
    general = controller.solver
    n = controller.n
    make: Callable[[QPHotPath], Any]
    if isinstance(general, DaqpSolver):
        direct = set(general.settings) <= set(DaqpDirect.SETTINGS_NAMES) and _direct_verified()

        def make(hot: QPHotPath) -> Any:
            return DaqpDirect(hot.ws, general.settings) if direct else _DaqpModel(general, n)

    elif isinstance(general, ProxqpSolver):

        def make(hot: QPHotPath) -> Any:
            return _Proxqp(general, n)

    elif isinstance(general, OsqpSolver):

        def make(hot: QPHotPath) -> Any:
            return _Osqp(general, n, hot._px)

    else:
        return None
    return QPHotPath(controller, make)


def dls_hot_path(controller: Any) -> DLSHotPath | None:
    """The hot path for ``controller`` (a DLSController) on a DHChain, else ``None``."""
    return DLSHotPath(controller) if _usable(controller) else None
