r"""The tasks form's whole step in one kernel: the built-in tasks' rows, the joint box, the
cascade of :mod:`qpik.compiled.levels_kernels` with daqp's C routines, and the result.

:func:`tasks_daqp` (the entry, compiled on first use) runs what
:meth:`qpik.controller.QPController.step` with ``tasks=`` runs on the general path, in the same
order and with the same formulas:

1. the tip's kinematics from one forward pass
   (:func:`~qpik.compiled.kinematics.tip_kinematics_packed`);
2. every task's rows (:func:`task_rows_kernel`), stacked per level as
   :func:`qpik.qp.stack_level` stacks them: ``A = W^{1/2} J``, ``b = W^{1/2} u``, the first
   level's scalable part ``W^{1/2} u_s``, and ``z`` the sum of the null-space terms;
3. the joint box (:func:`~qpik.compiled.box.joint_box_kernel`);
4. the weighted level or the strict cascade (:func:`~qpik.compiled.levels_kernels.
   levels_daqp_loop`);
5. the command clipped into the box, the active joints, the progress ratio of the first level
   and the status (:func:`~qpik.compiled.qp_kernels.status_code`), and each level's report
   (achieved ``A_k v``, commanded ``b_k`` (``+ s b_s`` on the first level), their distance).

The task formulas are those of :mod:`qpik.tasks` (world frame, linear rows first):

==============  ============  ==========================================================
kind            ``J``         ``u``
==============  ============  ==========================================================
position        ``J_v``       ``K (p* − p) + ṗ*``
orientation     ``J_ω``       ``K rotvec(R* Rᵀ) + ω*``
pose            ``[J_v; J_ω]`` ``K [p* − p; rotvec(R* Rᵀ)] + ẋ*``
posture         ``I``         ``K (q* − q)``
damping         ``I``         ``0``
manipulability  (``z``)       ``z += k ∇w``
==============  ============  ==========================================================

Layout. ``itab`` (int64): :data:`I_HEADER` entries (tasks, levels, rows, first-level rows,
stages, strict, offset of ``offsets``, region sizes, ``z`` given), then :data:`TASK_INTS` per
task (kind, level, first row, rows, offset of its live values in ``fbuf``, offset of its
constants, full weight 0/1),
then ``offsets`` (levels + 1) and ``wflags`` (levels, zeros). ``fbuf`` (float64) holds the
regions of :func:`fbuf_regions`. A task's constants are ``[K, W^{1/2}]`` (``(m,)`` diagonal or
``(m, m)`` row-major); its live values (written by its setters, gathered into ``fbuf`` every
step) are the target, then for position, orientation and pose the feed-forward, a 0/1 flag,
the scalable part and a 0/1 flag.

Return codes: :data:`~qpik.compiled.levels_kernels.DONE`, or :data:`BAD_INPUT` (a wrong length
or a non-finite ``q``, ``v_prev``, ``a_prev``), :data:`BAD_ROWS` (rows not finite, a scalable
part below the first level), :data:`~qpik.compiled.levels_kernels.FAILED` (a QP block daqp did
not solve: its index in ``ws[FAILED_QP]``). Anything but ``DONE`` sends the step to the general
path, which raises or falls back as it always does.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from . import daqp_direct
from .box import joint_box_kernel
from .jit import COMPILE_ERRORS, entry, jit
from .kinematics import tip_kinematics_packed, tip_size
from .levels_kernels import DONE, PHASE, SCALE, SOLVED, START, levels_daqp_loop, scratch_views
from .qp_kernels import (
    UNREACHABLE_RATIO,
    all_finite,
    clip_active,
    progress_ratio_kernel,
    status_code,
)
from .rotation_kernels import pose_error_kernel, rotation_error_kernel
from .task_rows import (
    KIND_DAMPING,
    KIND_MANIPULABILITY,
    KIND_ORIENTATION,
    KIND_POSITION,
    KIND_POSTURE,
    weighted_rows_kernel,
)

#: ``itab`` header: tasks, levels, rows, first-level rows, stages, strict, offset of
#: ``offsets``, sizes of the constants, live values and robot parameters, ``z`` given (0/1)
I_HEADER = 12
TASKS_, LEVELS_, ROWS_, ROWS0_, STAGES_, STRICT_, OFFSETS_ = 0, 1, 2, 3, 4, 5, 6
CONSTS_, LIVE_, ROBOT_, HAS_Z = 7, 8, 9, 10
#: ints per task: kind, level, first row, rows, live offset, constants offset, full weight
TASK_INTS = 7
# return codes besides DONE / FAILED
BAD_INPUT, BAD_ROWS = -3, -4
#: ``params`` of the entry (a region of ``fbuf``): the cascade's 4 (damping λ, strict
#: regularisation, scale weight, strict), then ``dt``, the jerk flag, the robot's kind, and
#: the given-command flag (:data:`GIVEN_`)
PARAMS = 8
#: ``params[GIVEN_]`` not 0: no cascade; the command is the ``given`` region of ``fbuf``
#: (clipped to the box), the step a fallback (no level solved, ``scale`` 0 with a scalable
#: part, else 1), reported as every step is (the relaxed rows' point, :mod:`qpik.limits.relax`)
GIVEN_ = 7


@jit()
def result_size(n, rows):
    """Length of a step's result: the hot step's ``7 n + 6`` (:func:`~qpik.compiled.
    step_kernels.out_views`), scale, levels solved, status, unreachable, then each row's
    achieved and commanded value and each level's residual (``rows + levels`` at most
    ``2 rows + rows``)."""
    return 7 * n + 10 + 3 * rows


@jit()
def fbuf_regions(fbuf, n, rows, rows0, consts, live, robot):
    """The regions of ``fbuf``: ``(consts, live, robot params, A (rows, n), b, u_s (rows0,),
    z (n,), lim (6, n), kin (tip_size(n),), params (PARAMS,), J scratch (6, n), u scratch (6,),
    s scratch (6,), W (0, 0), G (0, n), empty (0,), given (n,))``."""
    o = 0
    c = fbuf[o : o + consts]
    o += consts
    lv = fbuf[o : o + live]
    o += live
    rp = fbuf[o : o + robot]
    o += robot
    A = fbuf[o : o + rows * n].reshape((rows, n))
    o += rows * n
    b = fbuf[o : o + rows]
    o += rows
    u_s = fbuf[o : o + rows0]
    o += rows0
    z = fbuf[o : o + n]
    o += n
    lim = fbuf[o : o + 6 * n].reshape((6, n))
    o += 6 * n
    kin = fbuf[o : o + tip_size(n)]
    o += tip_size(n)
    params = fbuf[o : o + PARAMS]
    o += PARAMS
    Jt = fbuf[o : o + 6 * n].reshape((6, n))
    o += 6 * n
    ut = fbuf[o : o + 6]
    o += 6
    st = fbuf[o : o + 6]
    o += 6
    W = fbuf[o:o].reshape((0, 0))
    G = fbuf[o:o].reshape((0, n))
    empty = fbuf[o:o]
    given = fbuf[o : o + n]
    return c, lv, rp, A, b, u_s, z, lim, kin, params, Jt, ut, st, W, G, empty, given


@jit()
def fbuf_size(n, rows, rows0, consts, live, robot):
    """Length of ``fbuf`` (:func:`fbuf_regions`)."""
    return consts + live + robot + rows * n + 2 * rows + rows0 + 14 * n + tip_size(n) + 20


@jit()
def task_rows_kernel(q, itab, consts, live, pose, jac, grad, A, b, u_s, z, Jt, ut, st):
    """Every task's rows into ``A, b, u_s`` and the null-space terms into ``z`` (module doc);
    returns whether the first level has a scalable part, or -1 for a scalable part below the
    first level."""
    n = q.shape[0]
    tasks = itab[TASKS_]
    for i in range(z.shape[0]):
        z[i] = 0.0
    for i in range(u_s.shape[0]):
        u_s[i] = 0.0
    any_scalable = 0
    for t in range(tasks):
        row = I_HEADER + TASK_INTS * t
        kind, level, r0, m = itab[row], itab[row + 1], itab[row + 2], itab[row + 3]
        lo, co, full = itab[row + 4], itab[row + 5], itab[row + 6]
        gain = consts[co]
        c = consts[co + 1 :]
        if kind == KIND_MANIPULABILITY:
            for i in range(n):
                z[i] += gain * grad[i]
            continue
        if kind == KIND_POSTURE or kind == KIND_DAMPING:  # J = I: the rows are W^{1/2}
            posture = kind == KIND_POSTURE
            for i in range(n):
                if full == 0:
                    for j in range(n):
                        A[r0 + i, j] = 0.0
                    A[r0 + i, i] = c[i]
                    b[r0 + i] = c[i] * (gain * (live[lo + i] - q[i])) if posture else 0.0
                    continue
                acc = 0.0
                for k in range(n):
                    A[r0 + i, k] = c[i * n + k]
                    if posture:
                        acc += c[i * n + k] * (gain * (live[lo + k] - q[k]))
                b[r0 + i] = acc
            continue
        has_s = False
        # position, orientation, pose: the target, then ff, flag, scalable, flag
        if kind == KIND_POSITION:
            f = 3
            for i in range(3):
                ut[i] = gain * (live[lo + i] - pose[i, 3])
                for j in range(n):
                    Jt[i, j] = jac[i, j]
            lo += 3
        elif kind == KIND_ORIENTATION:
            f = 3
            rotation_error_kernel(live[lo : lo + 9].reshape((3, 3)), pose, ut, 0)
            for i in range(3):
                ut[i] *= gain
                for j in range(n):
                    Jt[i, j] = jac[3 + i, j]
            lo += 9
        else:
            f = 6
            pose_error_kernel(live[lo : lo + 16].reshape((4, 4)), pose, ut)
            for i in range(6):
                ut[i] *= gain
                for j in range(n):
                    Jt[i, j] = jac[i, j]
            lo += 16
        if live[lo + f] != 0.0:
            for i in range(f):
                ut[i] += live[lo + i]
        if live[lo + 2 * f + 1] != 0.0:
            has_s = True
            for i in range(f):
                st[i] = live[lo + f + 1 + i]
        else:
            for i in range(f):
                st[i] = 0.0
        if has_s:
            if level != 0:
                return -1
            any_scalable = 1
        weighted_rows_kernel(Jt, ut, st, m, n, c, full, A, b, u_s, r0, level == 0)
    return any_scalable


def _tasks_daqp(q, v_prev, a_prev, itab, fbuf, ws, handles, out, G, h):
    """The module doc's step into ``out`` (:func:`result_size`), under the limit rows
    ``G v ≤ h`` ((p, n) and (p,), p = 0: none; ``ws`` and ``handles`` a workspace of ``p``
    rows); the return code."""
    n = q.shape[0]
    rows, rows0 = itab[ROWS_], itab[ROWS0_]
    levels = itab[LEVELS_]
    c, live, rp, A, b, u_s, z, lim, kin, params, Jt, ut, st, W, _G, empty, given = fbuf_regions(
        fbuf, n, rows, rows0, itab[CONSTS_], itab[LIVE_], itab[ROBOT_]
    )
    if v_prev.shape[0] != n or (a_prev.shape[0] != 0 and a_prev.shape[0] != n):
        return BAD_INPUT
    if G.shape[1] != n or h.shape[0] != G.shape[0] or int(ws[1]) != G.shape[0]:
        return BAD_INPUT
    if not (all_finite(v_prev) and all_finite(a_prev)):
        return BAD_INPUT
    w = tip_kinematics_packed(q, rp, int(params[6]), kin)
    if not np.isfinite(w):
        return BAD_INPUT
    pose = kin[:16].reshape((4, 4))
    jac = kin[16 : 16 + 6 * n].reshape((6, n))
    grad = kin[16 + 6 * n : 16 + 7 * n]
    scalable = task_rows_kernel(q, itab, c, live, pose, jac, grad, A, b, u_s, z, Jt, ut, st)
    if scalable < 0:
        return BAD_ROWS
    rows_ok = all_finite(b) and all_finite(A.reshape(rows * n))
    if not (rows_ok and all_finite(u_s) and all_finite(z)):
        return BAD_ROWS
    v, x = out[0:n], out[n : n + 3]
    lo, hi = out[n + 3 : 2 * n + 3], out[2 * n + 3 : 3 * n + 3]
    lo_src, hi_src = out[3 * n + 3 : 4 * n + 3], out[4 * n + 3 : 5 * n + 3]
    relaxed, active = out[5 * n + 3 : 6 * n + 3], out[6 * n + 3 : 7 * n + 3]
    joint_box_kernel(
        q, v_prev, a_prev, params[4], params[5] != 0.0, lim, lo, hi, lo_src, hi_src, relaxed
    )
    offsets = itab[itab[OFFSETS_] : itab[OFFSETS_] + levels + 1]
    wflags = itab[itab[OFFSETS_] + levels + 1 : itab[OFFSETS_] + 2 * levels + 1]
    zz = z if itab[HAS_Z] != 0 else empty
    if params[GIVEN_] != 0.0:
        v_bar = given
        ws[SCALE] = 0.0 if scalable == 1 else 1.0
        ws[SOLVED] = 0.0
    else:
        ws[PHASE] = START
        us = u_s if scalable == 1 else empty
        code = levels_daqp_loop(
            A, b, A, W, offsets, wflags, us, zz, G, h, empty, lo, hi, params[:4], ws, handles
        )
        if code != DONE:
            return code
        v_bar = scratch_views(ws)[2]
    any_active = clip_active(v_bar, lo, hi, v, active)
    for i in range(3):
        x[i] = pose[i, 3]
    out[7 * n + 3] = w
    # the progress ratio of the first level's full command b + b_s
    b_full = scratch_views(ws)[8]
    for a_ in range(rows0):
        b_full[a_] = b[a_] + u_s[a_] if scalable == 1 else b[a_]
    ratio = progress_ratio_kernel(A[:rows0], b_full, q, lim[0], lim[1], lim[5])
    scale = ws[SCALE]
    unreachable = ratio < UNREACHABLE_RATIO
    out[7 * n + 4] = ratio
    out[7 * n + 6] = scale
    out[7 * n + 7] = ws[SOLVED]
    out[7 * n + 8] = status_code(unreachable, any_active, scale)
    out[7 * n + 9] = 1.0 if unreachable else 0.0
    # the level reports: achieved, commanded per row, then each level's residual
    o = 7 * n + 10
    for k in range(levels):
        r_lo, r_hi = offsets[k], offsets[k + 1]
        acc = 0.0
        for r in range(r_lo, r_hi):
            achieved = 0.0
            for j in range(n):
                achieved += A[r, j] * v[j]
            commanded = b[r] + scale * u_s[r] if (k == 0 and scalable == 1) else b[r]
            out[o + r] = achieved
            out[o + rows + r] = commanded
            acc += (achieved - commanded) * (achieved - commanded)
        out[o + 2 * rows + k] = np.sqrt(acc)
    return DONE


_V, _I = "float64[::1]", "int64[::1]"
TASKS_SIG = f"int64({_V}, {_V}, {_V}, {_I}, {_V}, {_V}, int64[:, ::1], {_V}, float64[:, ::1], {_V})"


@functools.cache
def tasks_daqp() -> Any:
    """:func:`_tasks_daqp` compiled when daqp's C routines are bound; else ``None``."""
    if not daqp_direct.direct_available():
        return None
    before = len(COMPILE_ERRORS)
    kernel = entry(TASKS_SIG)(_tasks_daqp)
    if len(COMPILE_ERRORS) > before:
        del COMPILE_ERRORS[before:]
        return None
    return kernel
