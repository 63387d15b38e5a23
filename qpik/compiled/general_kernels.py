r"""The general QP forms in one kernel with daqp: task rows, weight, user rows, task scaling,
strict priority.

:func:`general_step_kernel` is the whole step of :mod:`qpik.engine.general` when daqp's C
routines are bound (:mod:`qpik.compiled.daqp_binding`): the state
(:func:`~qpik.compiled.step_kernels.state`), the task Jacobian (position rows, and for a
6-row task the joint axes as the angular rows), the QP of :func:`~qpik.compiled.qp_kernels.
weighted_qp_kernel` with the user rows ``G v ≤ h`` as daqp's general constraints, daqp, and with
task scaling the second, scaled QP on its own daqp workspace, then
:func:`~qpik.compiled.qp_kernels.finish_kernel`. With the strict priority the task is stage 1
(regularised by ``strict_regularization``, ``z = 0``) and the ``z`` stage of
:meth:`qpik.hierarchy.Cascade.strict` follows on a third daqp workspace, from the kernels of
:mod:`qpik.compiled.strict_kernels` (the ones the general cascade calls); the stage's ``d ≤ n``
variables and live rows are padded to ``n`` variables and ``n + p`` rows that cannot bind.
The optional inputs ``u_s``, ``W``, ``G``, ``h`` are arguments, read in place (an absent one
has length 0); the buffer ``gws`` (:func:`general_views`, one per ``(n, m, p)``) keeps the QPs,
the cascade and the last weight ``W`` that passed the symmetric positive semi-definite check: a
weight that differs from it in any entry returns :data:`NEW_WEIGHT` before anything is computed,
and the caller checks it, stores it (:func:`general_views`' ``W`` and ``W_half``) and calls
again.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from . import daqp_binding
from .jit import COMPILE_ERRORS, entry, jit
from .qp_kernels import (
    ACTIVE_TOL,
    BOX_VIOLATION_TOL,
    SOLVER_FAILED,
    STATUS_BOUND_LIMITED,
    STATUS_OPTIMAL,
    all_finite,
    finish_kernel,
    progress_ratio_kernel,
    weighted_qp_kernel,
)
from .step_kernels import BAD_INPUT, OK, state, workspace_views
from .strict_kernels import (
    SLAB_WIDTH,
    TASK_TOL,
    center_is_optimal_kernel,
    in_box_kernel,
    keep_kernel,
    lift_kernel,
    project_kernel,
    snap_kernel,
    stage_rows_kernel,
)

#: daqp's "no bound" [same unit as the row]
DAQP_INF = 1e30
#: [n, m, p, W checked, scaled QP solved, ε, scale_weight, s, strict, strict regularisation,
#: z-stage outcome]
HEADER = 11
#: the step's ``W`` is not the checked one in ``gws`` (module doc): check it, store it, call again
NEW_WEIGHT = -8
#: how the strict step's ``z`` stage ended (``gws[10]``): solved, centre optimal, no freedom;
#: not run (a weighted step, or a failed stage)
STAGE_SOLVED, STAGE_CENTER, STAGE_PINNED, STAGE_NONE = 0.0, 1.0, 2.0, -1.0


@jit(inline=True)
def _qp_size(nv, rows):
    """Length of one QP's block: ``P`` (nv, nv), ``c``, ``A`` (rows, nv), ``lo``, ``hi``, ``x``,
    ``lam``."""
    return nv * nv + nv + rows * nv + 2 * (nv + rows) + nv + (nv + rows)


@jit(inline=True)
def _offsets(n, m, p):
    """Where in ``gws`` the blocks start: the three QPs, the cascade, the ``n`` zeros (the
    task's ``W, J, u_all`` start at :data:`HEADER`)."""
    qp1 = HEADER + m * m + m * n + m
    qp2 = qp1 + _qp_size(n, p)
    qp3 = qp2 + _qp_size(n + 1, p)  # the scaled QP: the scale s as variable n + 1
    cascade = qp3 + _qp_size(n, n + p)  # the z stage: the rows N y (box), then G N y
    zeros = cascade + n * n + n + m * n + m * m + 3 * n
    return qp1, qp2, qp3, cascade, zeros


@jit()
def general_size(n, m, p):
    """Length of ``gws`` for ``n`` joints, ``m`` task rows and ``p`` user rows."""
    return _offsets(n, m, p)[4] + n


@jit(inline=True)
def _task_views(gws, n, m):
    """``(W, J, u_all)``: the checked weight (m, m), the task Jacobian (m, n), ``u + u_s``."""
    o = HEADER
    W = gws[o : o + m * m].reshape((m, m))
    o += m * m
    J = gws[o : o + m * n].reshape((m, n))
    o += m * n
    return W, J, gws[o : o + m]


@jit(inline=True)
def qp_views(gws, o, nv, rows):
    """The views ``(P, c, A, lo, hi, x, lam)`` of a QP with ``nv`` variables and ``rows`` rows
    at offset ``o`` of ``gws``."""
    P = gws[o : o + nv * nv].reshape((nv, nv))
    o += nv * nv
    c = gws[o : o + nv]
    o += nv
    A = gws[o : o + rows * nv].reshape((rows, nv))
    o += rows * nv
    lo = gws[o : o + nv + rows]
    o += nv + rows
    hi = gws[o : o + nv + rows]
    o += nv + rows
    x = gws[o : o + nv]
    o += nv
    return P, c, A, lo, hi, x, gws[o : o + nv + rows]


#: the name :mod:`qpik.compiled.levels_kernels` imports
_qp_views = qp_views


@jit(inline=True)
def _v_bar(gws, o, n, m):
    """The cascade's ``v̄`` (n,): the snapped solution of the stage above."""
    o += n * n + n + m * n + m * m
    return gws[o : o + n]


@jit(inline=True)
def _cascade_views(gws, o, n, m):
    """The strict cascade's ``(N, width, kept, W_half, v_bar, v_k, z_y)`` at offset ``o``."""
    N = gws[o : o + n * n].reshape((n, n))
    o += n * n
    width = gws[o : o + n]
    o += n
    kept = gws[o : o + m * n].reshape((m, n))
    o += m * n
    W_half = gws[o : o + m * m].reshape((m, m))
    o += m * m
    v_bar, v_k, z_y = gws[o : o + n], gws[o + n : o + 2 * n], gws[o + 2 * n : o + 3 * n]
    return N, width, kept, W_half, v_bar, v_k, z_y


@jit()
def general_views(gws):
    """Views of ``gws``: ``(W, J, u_all)`` of the task (``W`` the checked weight); the QPs
    ``(P, c, A, lo, hi, x, lam)`` with ``n`` variables, with ``n + 1`` (the scale ``s``) and the
    strict form's ``z`` stage (``n`` variables ``y``, ``n + p`` rows); the cascade's
    ``(N, width, kept, W_half, v_bar, v_k, z_y)``; ``n`` zeros. (The kernels take only the views
    they use: each costs its slice.)"""
    n, m, p = int(gws[0]), int(gws[1]), int(gws[2])
    o1, o2, o3, oc, oz = _offsets(n, m, p)
    W, J, u_all = _task_views(gws, n, m)
    qp1 = qp_views(gws, o1, n, p)
    qp2 = qp_views(gws, o2, n + 1, p)
    qp3 = qp_views(gws, o3, n, n + p)
    cascade = _cascade_views(gws, oc, n, m)
    return W, J, u_all, qp1, qp2, qp3, cascade, gws[oz : oz + n]


@jit()
def daqp_solve(handles):
    """daqp's ``update_ldp`` + ``solve`` on the workspace of ``handles``; True if solved."""
    if daqp_binding.c_update_ldp(np.int32(handles[3]), handles[0], handles[1]) < 0:
        return False
    daqp_binding.c_solve(handles[2], handles[0])
    return handles.view(np.int32)[2 * 8 + 8] >= 1


#: the name :mod:`qpik.compiled.levels_kernels` imports
_daqp_solve = daqp_solve


@jit()
def _bounded(x, lo, hi):
    """Whether a joint of ``x`` is within ``ACTIVE_TOL`` of a box edge."""
    for i in range(lo.shape[0]):
        if x[i] <= lo[i] + ACTIVE_TOL or x[i] >= hi[i] - ACTIVE_TOL:
            return True
    return False


@jit()
def _z_stage(gws, use_w, lo, hi, G, h, zz, h3):
    r"""The strict form's ``z`` stage (:meth:`qpik.hierarchy.Cascade.strict`): keep the task's
    rows (``W^{1/2} J``) at the snapped stage-1 solution ``v̄`` and solve
    :math:`\min \tfrac12\|v - z\|^2` over :math:`v = \bar v + N y` (:mod:`.strict_kernels`),
    unless no direction is free or ``y = 0`` is optimal. Leaves the step's velocity in
    ``v_bar`` (True) or returns False if daqp fails or its point leaves the box."""
    n, m, p = int(gws[0]), int(gws[1]), int(gws[2])
    _o1, _o2, o3, oc, _oz = _offsets(n, m, p)
    J = gws[HEADER + m * m : HEADER + m * m + m * n].reshape((m, n))
    N, width, kept, W_half, v_bar, v_k, z_y = _cascade_views(gws, oc, n, m)
    P3, c3, A3, lo3, hi3, x3, _l3 = qp_views(gws, o3, n, n + p)
    if use_w:
        for a in range(m):
            for j in range(n):
                t = 0.0
                for b in range(m):
                    t += W_half[a, b] * J[b, j]
                kept[a, j] = t
    else:
        for a in range(m):
            for j in range(n):
                kept[a, j] = J[a, j]
    d = keep_kernel(kept, lo, hi, TASK_TOL, SLAB_WIDTH, N, width)
    if d == 0:
        gws[10] = STAGE_PINNED
        return True
    none = kept[:0]
    project_kernel(none, zz[:0], N, v_bar, zz, none, zz[:0], z_y)
    weighted_qp_kernel(none, zz[:0], z_y, 1.0, W_half[:0, :0], zz[:0], 0.0, P3, c3)
    rows_hi, rows_lo = hi3[n:], lo3[n:]
    live = stage_rows_kernel(
        N, d, width, v_bar, lo, hi, G, h, zz[:0], A3, rows_hi, rows_lo, lo3[:n], hi3[:n]
    )
    if center_is_optimal_kernel(A3[:live, :d], rows_hi[:live], rows_lo[:live], c3[:d]):
        gws[10] = STAGE_CENTER
        return True
    for i in range(rows_hi.shape[0]):
        rows_hi[i] = min(rows_hi[i], DAQP_INF)
        rows_lo[i] = max(rows_lo[i], -DAQP_INF)
    if not daqp_solve(h3):
        return False
    lift_kernel(v_bar, N, x3, v_k)
    if not in_box_kernel(v_k, lo, hi, BOX_VIOLATION_TOL):
        return False
    snap_kernel(v_k, lo, hi, v_bar)
    gws[10] = STAGE_SOLVED
    return True


def _general_step(q, v_prev, u, z, a_prev, u_s, W, G, h, damping, gain, ws, out, gws, handles):
    """The module doc's step; a status index, :data:`BAD_INPUT`, :data:`NEW_WEIGHT` or
    :data:`SOLVER_FAILED` (``1`` or ``2`` subtracted further: ``-3`` the scaled QP, ``-4`` the
    strict ``z`` stage). ``u_s`` (m,) or (0,), ``W`` (m, m) or (0, 0), ``G`` (p, n), ``h`` (p,);
    ``handles`` (3, 16): the daqp workspaces of the three QPs. The scale ``s`` is written to
    ``gws[7]``."""
    n, m, p = int(gws[0]), int(gws[1]), int(gws[2])
    use_w, use_s, eps, weight = W.shape[0] != 0, u_s.shape[0] != 0, gws[5], gws[6]
    if not 0.0 <= damping < np.inf or u.shape[0] != m:
        return BAD_INPUT
    if (use_s and u_s.shape[0] != m) or (use_w and (W.shape[0] != m or W.shape[1] != m)):
        return BAD_INPUT
    if G.shape[0] != p or G.shape[1] != n or h.shape[0] != p:
        return BAD_INPUT
    o1, o2, _o3, oc, oz = _offsets(n, m, p)
    Wc, J, u_all = _task_views(gws, n, m)
    strict = gws[8] != 0.0
    if not (all_finite(u) and all_finite(u_s) and all_finite(h)):
        return BAD_INPUT
    for a in range(W.shape[0]):
        if not all_finite(W[a]):
            return BAD_INPUT
    for r in range(p):
        if not all_finite(G[r]):
            return BAD_INPUT
    if use_w:
        if gws[3] == 0.0:
            return NEW_WEIGHT
        for a in range(m):
            for b in range(m):
                if W[a, b] != Wc[a, b]:
                    return NEW_WEIGHT
    gws[4], gws[10] = 0.0, STAGE_NONE
    code = state(q, v_prev, z, a_prev, gain, ws, out)
    if code != OK:
        return code
    _params, kin, lim, zz, _P, _c, _lo, _hi, _px = workspace_views(ws)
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
    # the weighted level, or the strict form's stage 1 (the task alone, regularised by ε and
    # z = 0: qpik.hierarchy.Cascade.first)
    z1 = gws[oz : oz + n] if strict else zz  # stage 1 of the strict form: z = 0
    lam1 = gws[9] if strict else damping
    P1, c1, A1, lo1, hi1, x1, _l1 = qp_views(gws, o1, n, p)
    scal[2] = weighted_qp_kernel(J, u_all, z1, lam1, W, u_s[:0], 0.0, P1, c1)
    for i in range(n):
        lo1[i], hi1[i] = lo[i], hi[i]
    for r in range(p):
        for j in range(n):
            A1[r, j] = G[r, j]
        lo1[n + r], hi1[n + r] = -DAQP_INF, h[r]
    if not daqp_solve(handles[0]):
        return SOLVER_FAILED
    x = x1
    s = 1.0
    if use_s and _bounded(x1, lo, hi):
        P2, c2, A2, lo2, hi2, x2, _l2 = qp_views(gws, o2, n + 1, p)
        weighted_qp_kernel(J, u, z1, eps, W, u_s, weight, P2, c2)
        for i in range(n):
            lo2[i], hi2[i] = lo[i], hi[i]
        lo2[n], hi2[n] = 0.0, 1.0
        for r in range(p):
            for j in range(n):
                A2[r, j] = G[r, j]
            A2[r, n] = 0.0
            lo2[n + 1 + r], hi2[n + 1 + r] = -DAQP_INF, h[r]
        if not daqp_solve(handles[1]):
            return SOLVER_FAILED - 1
        gws[4] = 1.0
        x = x2[:n]
        s = min(max(x2[n], 0.0), 1.0)
    gws[7] = s
    if strict:
        v_bar = _v_bar(gws, oc, n, m)
        snap_kernel(x, lo, hi, v_bar)
        if not _z_stage(gws, use_w, lo, hi, G, h, zz, handles[2]):
            return SOLVER_FAILED - 2
        x = v_bar
    code = finish_kernel(x, lo, hi, v, active, scal[1])
    if code == STATUS_OPTIMAL and s < 1.0 - 1e-9:
        return STATUS_BOUND_LIMITED
    return code


_general_core = jit(inline=True)(_general_step)


def _task_step(q, v_prev, u, z, a_prev, damping, gain, ws, out, gws, handles):
    """:func:`_general_step` without ``u_s``, ``W``, ``G``, ``h`` (the task alone: the pose
    task, a strict cascade), so that the call does not pass four empty arrays."""
    none = ws[:0]
    n = int(ws[0])
    return _general_core(
        q, v_prev, u, z, a_prev, none, none.reshape((0, 0)), none.reshape((0, n)), none,
        damping, gain, ws, out, gws, handles,
    )  # fmt: skip


_A = "float64[::1]"
_M = "float64[:, ::1]"
GENERAL_SIG = (
    f"int64({_A}, {_A}, {_A}, {_A}, {_A}, {_A}, {_M}, {_M}, {_A}, float64, float64, {_A}, {_A}, "
    f"{_A}, int64[:, ::1])"
)
TASK_SIG = f"int64({_A}, {_A}, {_A}, {_A}, {_A}, float64, float64, {_A}, {_A}, {_A}, int64[:, ::1])"


def _compile(signature: str, fn: Any) -> Any:
    """``fn`` compiled with ``signature`` when daqp's C routines are bound; else ``None``."""
    if not daqp_binding.direct_available():
        return None
    before = len(COMPILE_ERRORS)
    kernel = entry(signature)(fn)
    if len(COMPILE_ERRORS) > before:  # not fatal: the Python route of qpik.engine.general
        del COMPILE_ERRORS[before:]
        return None
    return kernel


@functools.cache
def general_step_kernel() -> Any:
    """:func:`_general_step` compiled, when daqp's C routines are bound; else ``None``."""
    return _compile(GENERAL_SIG, _general_step)


@functools.cache
def task_step_kernel() -> Any:
    """:func:`_task_step` compiled, when daqp's C routines are bound; else ``None``."""
    return _compile(TASK_SIG, _task_step)
