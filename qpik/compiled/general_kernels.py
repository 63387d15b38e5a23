r"""The general QP forms in one kernel with daqp: task rows, weight, user rows, task scaling.

:func:`general_step_kernel` is the whole step of :mod:`qpik.compiled.general` when daqp's C
routines are bound (:mod:`qpik.compiled.daqp_direct`): the state
(:func:`~qpik.compiled.step_kernels.state`), the task Jacobian (position rows, and for a
6-row task the joint axes as the angular rows), the QP of :func:`~qpik.compiled.qp_kernels.
weighted_qp_kernel` with the user rows ``G v ≤ h`` as daqp's general constraints, daqp, and with
task scaling the second, scaled QP on its own daqp workspace, then
:func:`~qpik.compiled.qp_kernels.finish_kernel`. Its buffer ``gws`` is laid out by
:func:`general_views` for one ``(n, m, p)``.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from . import daqp_direct
from .jit import COMPILE_ERRORS, entry, jit
from .qp_kernels import (
    ACTIVE_TOL,
    SOLVER_FAILED,
    STATUS_BOUND_LIMITED,
    STATUS_OPTIMAL,
    finish_kernel,
    progress_ratio_kernel,
    weighted_qp_kernel,
)
from .step_kernels import BAD_INPUT, OK, state, workspace_views

#: daqp's "no bound" [same unit as the row]
DAQP_INF = 1e30
HEADER = 10  # [n, m, p, has_W, has_u_s, ε, scale_weight, s, strict, strict regularisation]


@jit()
def general_size(n, m, p):
    """Length of ``gws`` for ``n`` joints, ``m`` task rows and ``p`` user rows."""
    n1 = n + 1
    task = m + m * m + p * n + p + m * n + m
    qp1 = n * n + n + p * n + 2 * (n + p) + n + (n + p)
    qp2 = n1 * n1 + n1 + p * n1 + 2 * (n1 + p) + n1 + (n1 + p)
    r = m + p  # the strict form's stage 2: rows J (two-sided), then G
    qp3 = n * n + n + r * n + 2 * (n + r) + n + (n + r)
    return HEADER + task + qp1 + qp2 + qp3 + n


@jit()
def general_views(gws):
    """Views of ``gws``: ``(u_s, W, G, h, J, u_all)`` of the task, then the two QPs
    ``(P, c, A, lo, hi, x, lam)`` (``n`` variables, and ``n + 1`` with the scale ``s``)."""
    n, m, p = int(gws[0]), int(gws[1]), int(gws[2])
    o = HEADER
    u_s = gws[o : o + m]
    o += m
    W = gws[o : o + m * m].reshape((m, m))
    o += m * m
    G = gws[o : o + p * n].reshape((p, n))
    o += p * n
    h = gws[o : o + p]
    o += p
    J = gws[o : o + m * n].reshape((m, n))
    o += m * n
    u_all = gws[o : o + m]
    o += m
    qps = []
    for nv in (n, n + 1):
        P = gws[o : o + nv * nv].reshape((nv, nv))
        o += nv * nv
        c = gws[o : o + nv]
        o += nv
        A = gws[o : o + p * nv].reshape((p, nv))
        o += p * nv
        lo = gws[o : o + nv + p]
        o += nv + p
        hi = gws[o : o + nv + p]
        o += nv + p
        x = gws[o : o + nv]
        o += nv
        lam = gws[o : o + nv + p]
        o += nv + p
        qps.append((P, c, A, lo, hi, x, lam))
    r = m + p
    P3 = gws[o : o + n * n].reshape((n, n))
    o += n * n
    c3 = gws[o : o + n]
    o += n
    A3 = gws[o : o + r * n].reshape((r, n))
    o += r * n
    lo3 = gws[o : o + n + r]
    o += n + r
    hi3 = gws[o : o + n + r]
    o += n + r
    x3 = gws[o : o + n]
    o += n
    lam3 = gws[o : o + n + r]
    o += n + r
    zeros = gws[o : o + n]
    return u_s, W, G, h, J, u_all, qps[0], qps[1], (P3, c3, A3, lo3, hi3, x3, lam3), zeros


@jit()
def _finite(x):
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return True


@jit()
def _daqp_solve(handles):  # type: ignore[no-untyped-def]
    """daqp's ``update_ldp`` + ``solve`` on the workspace of ``handles``; True if solved."""
    if daqp_direct._c_update_ldp(np.int32(handles[3]), handles[0], handles[1]) < 0:
        return False
    daqp_direct._c_solve(handles[2], handles[0])
    return handles.view(np.int32)[2 * 8 + 8] >= 1


def _general_step(q, v_prev, u, z, a_prev, damping, gain, ws, out, gws, h1, h2, h3):  # type: ignore[no-untyped-def]
    """The module doc's step; a status index, :data:`BAD_INPUT` or :data:`SOLVER_FAILED`
    (``1`` or ``2`` subtracted further: ``-2`` the first QP, ``-3`` the scaled one). The scale
    ``s`` is written to ``gws[7]``."""
    n, m, p = int(gws[0]), int(gws[1]), int(gws[2])
    use_w, use_s, eps, weight = gws[3] != 0.0, gws[4] != 0.0, gws[5], gws[6]
    if not 0.0 <= damping < np.inf or u.shape[0] != m:
        return BAD_INPUT
    u_s, W, G, h, J, u_all, qp1, qp2, qp3, zeros = general_views(gws)
    strict = gws[8] != 0.0
    if not (_finite(u) and _finite(u_s) and _finite(h)):
        return BAD_INPUT
    for a in range(m):
        if not _finite(W[a]):
            return BAD_INPUT
    for r in range(p):
        if not _finite(G[r]):
            return BAD_INPUT
    code = state(q, v_prev, z, a_prev, gain, ws, out)
    if code != OK:
        return code
    _params, kin, lim, zz, _P, _c, _lo, _hi, _px = workspace_views(ws)
    Wk = W if use_w else W[:0, :0]
    for j in range(n):
        for a in range(3):
            J[a, j] = kin[3 + a * n + j]
        if m == 6:
            for a in range(3):
                J[3 + a, j] = kin[3 + 4 * n + 3 * j + a]  # joint axis j: the angular column
    for a in range(m):
        u_all[a] = u[a] + u_s[a] if use_s else u[a]
    v, lo, hi = out[0:n], out[n + 3 : 2 * n + 3], out[2 * n + 3 : 3 * n + 3]
    active, scal = out[6 * n + 3 : 7 * n + 3], out[7 * n + 3 : 7 * n + 6]
    scal[1] = progress_ratio_kernel(J, u_all, q, lim[0], lim[1], lim[5])
    P1, c1, A1, lo1, hi1, x1, _l1 = qp1
    if strict:  # stage 1: the task alone, ½‖Jv − u‖²_W + ½ε²‖v‖² (qpik.qp.strict_stage1_qp)
        scal[2] = weighted_qp_kernel(J, u_all, zeros, gws[9], Wk, u_s[:0], 0.0, P1, c1)
    else:
        scal[2] = weighted_qp_kernel(J, u_all, zz, damping, Wk, u_s[:0], 0.0, P1, c1)
    for i in range(n):
        lo1[i], hi1[i] = lo[i], hi[i]
    for r in range(p):
        for j in range(n):
            A1[r, j] = G[r, j]
        lo1[n + r], hi1[n + r] = -DAQP_INF, h[r]
    if not _daqp_solve(h1):
        return SOLVER_FAILED
    x = x1
    s = 1.0
    if strict:  # stage 2: min ½‖v − z‖² keeping |J v − J v1| ≤ δ (qpik.qp.strict_stage2_qp)
        P3, c3, A3, lo3, hi3, x3, _l3 = qp3
        nu = 0.0
        for a in range(m):
            nu += u_all[a] * u_all[a]
        tol = 1e-9 + 1e-9 * np.sqrt(nu)
        for i in range(n):
            for j in range(n):
                P3[i, j] = 1.0 if i == j else 0.0
            c3[i] = -zz[i]
            lo3[i], hi3[i] = lo[i], hi[i]
        for a in range(m):
            jv = 0.0
            for j in range(n):
                A3[a, j] = J[a, j]
                jv += J[a, j] * x1[j]
            lo3[n + a], hi3[n + a] = jv - tol, jv + tol
        for r in range(p):
            for j in range(n):
                A3[m + r, j] = G[r, j]
            lo3[n + m + r], hi3[n + m + r] = -DAQP_INF, h[r]
        if not _daqp_solve(h3):
            return SOLVER_FAILED - 2
        x = x3
    bound = False
    for i in range(n):
        bound = bound or x1[i] <= lo[i] + ACTIVE_TOL or x1[i] >= hi[i] - ACTIVE_TOL
    if use_s and bound and not strict:
        P2, c2, A2, lo2, hi2, x2, _l2 = qp2
        weighted_qp_kernel(J, u, zz, eps, Wk, u_s, weight, P2, c2)
        for i in range(n):
            lo2[i], hi2[i] = lo[i], hi[i]
        lo2[n], hi2[n] = 0.0, 1.0
        for r in range(p):
            for j in range(n):
                A2[r, j] = G[r, j]
            A2[r, n] = 0.0
            lo2[n + 1 + r], hi2[n + 1 + r] = -DAQP_INF, h[r]
        if not _daqp_solve(h2):
            return SOLVER_FAILED - 1
        x = x2[:n]
        s = min(max(x2[n], 0.0), 1.0)
    gws[7] = s
    code = finish_kernel(x, lo, hi, v, active, scal[1])
    if code == STATUS_OPTIMAL and s < 1.0 - 1e-9:
        return STATUS_BOUND_LIMITED
    return code


_A = "float64[::1]"
GENERAL_SIG = (
    f"int64({_A}, {_A}, {_A}, {_A}, {_A}, float64, float64, {_A}, {_A}, {_A}, "
    "int64[::1], int64[::1], int64[::1])"
)


@functools.cache
def general_step_kernel() -> Any:
    """:func:`_general_step` compiled, when daqp's C routines are bound; else ``None``."""
    if daqp_direct.qp_daqp_kernel is None:
        return None
    before = len(COMPILE_ERRORS)
    kernel = entry(GENERAL_SIG)(_general_step)
    if len(COMPILE_ERRORS) > before:  # not fatal: the Python route of qpik.compiled.general
        del COMPILE_ERRORS[before:]
        return None
    return kernel
