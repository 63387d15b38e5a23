"""The hot step's kernels: the persistent workspace, the build and the closed-form step.

:func:`qp_build_kernel` checks the inputs (lengths, finite values, ``λ, k >= 0``), then runs
the kinematics of the workspace's kind (:func:`qpik.compiled.kinematics.robot_kinematics`: a
DH chain or a URDF tree chain), ``z = k ∇w``, the joint box
(:func:`qpik.compiled.box.joint_box_kernel`), the progress ratio and the scaled QP
(:mod:`qpik.compiled.qp_kernels`) on one persistent buffer ``ws`` (:func:`workspace_views`),
and writes the step's result buffer ``out`` (:func:`out_views`). :func:`qp_finish_kernel`
finishes a solved step; :func:`dls_hot_kernel` is the closed-form step in one kernel.
Return codes: :data:`OK`, :data:`BAD_INPUT` (the general path raises the error naming the
input), :data:`SOLVER_FAILED`, or a status index (:mod:`qpik.compiled.qp_kernels`).
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np

from . import box, dh_kernels, kinematics, qp_kernels, tree_kernels
from .box import joint_box_kernel
from .dh_kernels import dls_kernel
from .jit import jit, lazy_entries, plain_namespace
from .kinematics import (
    dh_params_size,
    robot_kinematics,
    tree_params_size,
    unpack_buffer,
    unpack_rotation,
)
from .qp_kernels import (
    SOLVER_FAILED,
    STATUS_OPTIMAL,
    STATUS_UNREACHABLE,
    UNREACHABLE_RATIO,
    finish_kernel,
    progress_ratio_kernel,
    weighted_qp_kernel,
)

HEADER = 4  # [n, dt, use_jerk, kind] (workspace_size_kernel)
OK = 0
BAD_INPUT = -1  # a non-finite input: the general path raises the error naming it
EMPTY = np.zeros(0)

_A = "float64[::1]"
BUILD_SIG = f"int64({_A}, {_A}, {_A}, {_A}, {_A}, float64, float64, {_A}, {_A})"
FINISH_SIG = f"int64({_A}, boolean, {_A}, int64)"
STATE_SIG = f"int64({_A}, {_A}, {_A}, {_A}, float64, {_A}, {_A})"
DLS_SIG = f"int64({_A}, {_A}, {_A}, {_A}, float64, float64, {_A}, {_A})"


@jit()
def _all_finite(x):
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return True


@jit(inline=True)
def workspace_views(ws):
    """Views of the persistent buffer ``ws`` (layout of :func:`workspace_size_kernel`)."""
    n = int(ws[0])
    o = HEADER
    size = params_size(n)
    params = ws[o : o + size]
    o += size
    kin = ws[o : o + 12 + 13 * n]
    o += 12 + 13 * n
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


@jit()
def workspace_solution(ws):
    """The solver-solution slot ``xs`` (n,) of ``ws`` (daqp writes it; ``lam`` (n,) follows)."""
    n = int(ws[0])
    end = workspace_size_kernel(n)
    return ws[end - 2 * n : end - n]


@jit()
def params_size(n):
    """Length of the workspace's robot parameters: the larger of a DH chain's
    (:func:`~qpik.compiled.kinematics.dh_params_size`) and a tree chain's
    (:func:`~qpik.compiled.kinematics.tree_params_size`) layout."""
    return max(dh_params_size(n), tree_params_size(n))


@jit()
def workspace_size_kernel(n):
    """Length of the persistent buffer: header ``[n, dt, use_jerk, kind]`` (``kind``: the
    kinematics kind, :data:`~qpik.compiled.kinematics.KIND_DH` or
    :data:`~qpik.compiled.kinematics.KIND_TREE`), the robot's parameters
    (:func:`params_size`), the kinematics buffer, limits (6, n), ``z``, ``P`` (n, n), ``c``,
    ``lo``, ``hi``, the upper triangle of ``P`` column by column ``px`` (osqp's CSC values),
    ``xs``, ``lam``."""
    return HEADER + params_size(n) + (12 + 13 * n) + 6 * n + n + n * n + 5 * n + n * (n + 1) // 2


@jit(inline=True)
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


@jit(inline=True)
def build(q, v_prev, u, z, a_prev, damping, gain, ws, out, task):
    """The build of the module doc. Inputs checked (lengths, finite, ``damping`` [m] and
    ``gain`` finite and ``>= 0``), kinematics, ``z`` (into the workspace), ``x``, ``w`` and the
    box (into ``out``); with ``task`` (``u`` (3,), the position task's velocity [m/s]) also the
    progress ratio, the scaled QP and ``P``'s upper triangle for osqp. :data:`OK` or
    :data:`BAD_INPUT`. ``z`` and ``a_prev`` of length 0 mean ``z = gain ∇w`` and ``a_prev = 0``.
    """
    n = int(ws[0])
    dt = ws[1]
    use_jerk = ws[2] != 0.0
    if not (0.0 <= damping < np.inf and 0.0 <= gain < np.inf):
        return BAD_INPUT
    if q.shape[0] != n or v_prev.shape[0] != n or (task and u.shape[0] != 3):
        return BAD_INPUT
    if (z.shape[0] != n and z.shape[0] != 0) or (a_prev.shape[0] != n and a_prev.shape[0] != 0):
        return BAD_INPUT
    if not (_all_finite(q) and _all_finite(v_prev) and _all_finite(u)):
        return BAD_INPUT
    if not (_all_finite(z) and _all_finite(a_prev)):
        return BAD_INPUT
    params, kin, lim, zz, P, c, lo_s, hi_s, px = workspace_views(ws)
    x, J, grad, axes, points, basis = unpack_buffer(kin, n)
    _v, x_out, lo, hi, lo_src, hi_src, relaxed, _active, scal = out_views(out, n)
    R = unpack_rotation(kin, n)
    w = robot_kinematics(q, params, ws[3], x, J, grad, axes, points, basis, R)
    for i in range(n):
        zz[i] = gain * grad[i] if z.shape[0] == 0 else z[i]
    x_out[0], x_out[1], x_out[2] = x[0], x[1], x[2]
    joint_box_kernel(q, v_prev, a_prev, dt, use_jerk, lim, lo, hi, lo_src, hi_src, relaxed)
    for i in range(n):
        lo_s[i] = lo[i]
        hi_s[i] = hi[i]
    scal[0] = w
    if task:
        scal[1] = progress_ratio_kernel(J, u, q, lim[0], lim[1], lim[5])
        none = ws[:0]
        scal[2] = weighted_qp_kernel(J, u, zz, damping, none.reshape((0, 0)), none, 0.0, P, c)
        k = 0
        for j in range(n):
            for i in range(j + 1):
                px[k] = P[i, j]
                k += 1
    return OK


@jit()
def state(q, v_prev, z, a_prev, gain, ws, out):
    """:func:`build` without the task: kinematics, ``z``, ``x``, ``w`` and the box."""
    return build(q, v_prev, ws[:0], z, a_prev, 0.0, gain, ws, out, False)


def state_kernel(q, v_prev, z, a_prev, gain, ws, out):
    """:func:`state`, compiled with an explicit signature (another argument type raises
    ``TypeError``)."""
    return build(q, v_prev, ws[:0], z, a_prev, 0.0, gain, ws, out, False)


@jit()
def qp_build(q, v_prev, u, z, a_prev, damping, gain, ws, out):
    """:func:`build` of the position task (``u`` (3,) [m/s])."""
    return build(q, v_prev, u, z, a_prev, damping, gain, ws, out, True)


def qp_build_kernel(q, v_prev, u, z, a_prev, damping, gain, ws, out):
    """:func:`qp_build`, the entry called from Python."""
    return qp_build(q, v_prev, u, z, a_prev, damping, gain, ws, out)


@jit()
def qp_finish(xs, found, out, n):
    """:func:`qpik.compiled.qp_kernels.finish_kernel` on the solver's point ``xs`` (n,) and the
    step's buffer: a status index or :data:`SOLVER_FAILED` (also when ``found`` is False or
    ``xs`` has the wrong length)."""
    v, _x, lo, hi, _lo_src, _hi_src, _relaxed, active, scal = out_views(out, n)
    if not found or xs.shape[0] != n:
        return SOLVER_FAILED
    return finish_kernel(xs, lo, hi, v, active, scal[1])


def qp_finish_kernel(xs, found, out, n):
    """:func:`qp_finish`, the entry called from Python."""
    return qp_finish(xs, found, out, n)


def dls_hot_kernel(q, v_prev, u, z, damping, gain, ws, out):
    """The closed-form step of :class:`~qpik.controller.DLSController`: checks, kinematics,
    ``z``, :func:`qpik.compiled.dh_kernels.dls_kernel`, the progress ratio. Returns a status index,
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
    x, J, grad, axes, points, basis = unpack_buffer(kin, n)
    v, x_out = out[0:n], out[n : n + 3]
    scal = out[7 * n + 3 : 7 * n + 6]
    R = unpack_rotation(kin, n)
    w = robot_kinematics(q, params, ws[3], x, J, grad, axes, points, basis, R)
    for i in range(n):
        zz[i] = gain * grad[i] if z.shape[0] == 0 else z[i]
    dls_kernel(J, u, damping, zz, v)
    if not _all_finite(v):
        return SOLVER_FAILED
    x_out[0], x_out[1], x_out[2] = x[0], x[1], x[2]
    scal[0] = w
    scal[1] = progress_ratio_kernel(J, u, q, lim[0], lim[1], lim[5])
    return STATUS_UNREACHABLE if scal[1] < UNREACHABLE_RATIO else STATUS_OPTIMAL


#: the entries called from Python, compiled on first reference (:func:`~qpik.compiled.jit.
#: lazy_entries`): a controller compiles only those of its step
LAZY_ENTRIES: dict[str, tuple[str, Callable[..., Any]]] = {
    "state_kernel": (STATE_SIG, state_kernel),
    "qp_build_kernel": (BUILD_SIG, qp_build_kernel),
    "qp_finish_kernel": (FINISH_SIG, qp_finish_kernel),
    "dls_hot_kernel": (DLS_SIG, dls_hot_kernel),
}
for _name in LAZY_ENTRIES:
    del globals()[_name]
__getattr__ = lazy_entries(__name__, LAZY_ENTRIES)


@functools.cache
def plain_kernels() -> SimpleNamespace:
    """Every kernel of the hot step (this module, :mod:`qpik.compiled.box`,
    :mod:`qpik.compiled.qp_kernels`, :mod:`qpik.compiled.kinematics`,
    :mod:`qpik.compiled.dh_kernels`, :mod:`qpik.compiled.tree_kernels`) as plain Python, all the
    way down, for the tests that compare the two runs of one source."""
    modules = [tree_kernels, dh_kernels, kinematics, box, qp_kernels, sys.modules[__name__]]
    return plain_namespace(modules)
