r"""Robot kinematics on packed arrays: the layouts and :func:`robot_kinematics` (the Python
side, ``DHArrays``, ``TreeArrays``, ``chain_kinematics``, ``CompiledKinematics``, is
:mod:`qpik.compiled.chain_arrays`).

The kernels of :mod:`qpik.compiled.dh_kernels` take fourteen arrays; here a robot is one parameter
vector and the results one buffer (:func:`unpack_buffer`), compiled with numba or run as plain
Python (:data:`HAVE_NUMBA`). Two kinds of robot share the buffer:

* :data:`KIND_DH`, a DH chain (:meth:`~qpik.compiled.chain_arrays.DHArrays.packed`,
  :func:`unpack_params`): the forward pass of :func:`qpik.compiled.dh_kernels.fk_jac_grad`;
* :data:`KIND_TREE`, a serial chain of a kinematic tree (a URDF chain,
  :meth:`~qpik.compiled.chain_arrays.TreeArrays.packed`, :func:`unpack_tree`): the forward pass of
  :func:`qpik.compiled.tree_kernels.pose_jacobian`, whose world Jacobian ``[J_v; J_ω]`` is split
  into the buffer's ``J = J_v`` and ``axes = J_ωᵀ``.

In both, ``axes`` holds the angular Jacobian columns :math:`J_{\omega,j}` (the joint axis
:math:`z_j` of a revolute joint, 0 for a prismatic one), so the positional Hessian of either is
:math:`H_{ij} = J_{\omega,\min(i,j)} \times J_{v,\max(i,j)}` and one
:func:`qpik.compiled.dh_kernels.manipulability_gradient` gives ``w`` and ``∇w`` of both.

:func:`tip_kinematics_packed` runs either kind's forward pass into a tip buffer
(:func:`unpack_tip`: the tip pose, the world Jacobian ``[J_v; J_ω]``, ``∇w``) for the robots'
Python methods (:mod:`qpik.robots.tip`), reading ``params`` only.
"""

from __future__ import annotations

import functools
import sys
from types import SimpleNamespace

import numpy as np

from . import dh_kernels, tree_kernels
from .dh_kernels import fk_jac_grad, jit, manipulability_gradient
from .jit import plain_namespace
from .tree_kernels import pose_jacobian

KIND_DH = 0
"""The kinematics kind of a DH chain (:func:`unpack_params`)."""
KIND_TREE = 1
"""The kinematics kind of a serial chain of a kinematic tree (:func:`unpack_tree`)."""


# Packed form: one parameter vector and one buffer instead of fourteen arrays, because numba's
# dispatch costs ~0.1 µs per argument, more than the forward pass of a 5-DOF arm.
@jit()
def unpack_params(params, n):
    """Views ``(d, a, cos_alpha, sin_alpha, offset, modified, base, tool)`` of ``params``.

    Layout (length ``5 n + 33``): ``d | a | cos α | sin α | offset`` (n each), ``base`` and
    ``tool`` (16 each, row-major), ``modified`` (1.0 or 0.0).
    """
    base = params[5 * n : 5 * n + 16].reshape((4, 4))
    tool = params[5 * n + 16 : 5 * n + 32].reshape((4, 4))
    return (
        params[0:n],
        params[n : 2 * n],
        params[2 * n : 3 * n],
        params[3 * n : 4 * n],
        params[4 * n : 5 * n],
        params[5 * n + 32] != 0.0,
        base,
        tool,
    )


@jit()
def unpack_buffer(buf, n):
    """Views ``(x, J, grad, axes, points, basis)`` of ``buf`` (length :data:`buffer_size`
    ``12 + 13 n``; its last 9 entries are the tool's orientation, :func:`unpack_rotation`)."""
    return (
        buf[0:3],
        buf[3 : 3 + 3 * n].reshape((3, n)),
        buf[3 + 3 * n : 3 + 4 * n],
        buf[3 + 4 * n : 3 + 7 * n].reshape((n, 3)),
        buf[3 + 7 * n : 3 + 10 * n].reshape((n, 3)),
        buf[3 + 10 * n : 3 + 13 * n].reshape((3, n)),
    )


@jit()
def unpack_rotation(buf, n):
    """The tool's world orientation ``R`` (3, 3) in ``buf`` (:func:`unpack_buffer`)."""
    return buf[3 + 13 * n : 12 + 13 * n].reshape((3, 3))


@jit()
def dh_params_size(n):
    """Length of a DH chain's parameter vector (:func:`unpack_params`): ``5 n + 33``."""
    return 5 * n + 33


@jit()
def tree_params_size(n):
    """Length of a tree chain's parameter vector (:func:`unpack_tree`): ``26 n + 32``."""
    return 16 * (n + 1) + 4 * n + 6 * n + 16


@jit()
def unpack_tree(params, n):
    """Views ``(fixed, axis, prismatic, J6, T)`` of a tree chain's ``params``.

    Layout (length :func:`tree_params_size`): the fixed transforms ``M_0 .. M_n``
    (n + 1, 4, 4) row-major, the unit joint axes (n, 3), ``prismatic`` (n,) as 1.0 or 0.0
    (:meth:`~qpik.compiled.chain_arrays.TreeArrays.packed`); then the forward pass's own
    buffers, the world Jacobian ``J6`` (6, n) and the tip pose ``T`` (4, 4), written by every
    call of :func:`tree_kinematics`.
    """
    o = 16 * (n + 1)
    fixed = params[0:o].reshape((n + 1, 4, 4))
    axis = params[o : o + 3 * n].reshape((n, 3))
    o += 3 * n
    prismatic = params[o : o + n]
    o += n
    J6 = params[o : o + 6 * n].reshape((6, n))
    o += 6 * n
    return fixed, axis, prismatic, J6, params[o : o + 16].reshape((4, 4))


@jit()
def tree_pass(q, fixed, axis, prismatic, T, J6, J_out, grad_out, axes, points, basis):
    """The tree chain's forward pass: :func:`qpik.compiled.tree_kernels.pose_jacobian` into the tip
    pose ``T`` (4, 4) and the world Jacobian ``J6`` (6, n), its rows split into ``J_out = J_v``
    (3, n) and ``axes = J_ωᵀ`` (n, 3), then
    :func:`qpik.compiled.dh_kernels.manipulability_gradient` into ``grad_out = ∇w`` (n,); returns
    ``w``. ``points`` (n, 3) and ``basis`` (3, n) are workspaces (the joint origins [m] after the
    call). Unchecked.
    """
    n = q.shape[0]
    pose_jacobian(q, fixed, axis, prismatic, T, J6, points)
    for j in range(n):
        for r in range(3):
            J_out[r, j] = J6[r, j]
            axes[j, r] = J6[3 + r, j]
    return manipulability_gradient(J_out, axes, basis, grad_out)


@jit()
def tree_fk_jac_grad(q, params, x_out, J_out, grad_out, axes, points, basis, R_out):
    """The outputs of :func:`fk_jac_grad` for a tree chain: ``x_out`` (3,) [m],
    ``J_out = J_v`` (3, n), ``axes = J_ωᵀ`` (n, 3), ``grad_out = ∇w`` (n,), ``R_out`` (3, 3);
    returns ``w``.

    :func:`tree_pass` on the model of ``params`` (:func:`unpack_tree`), with the pose and the
    world Jacobian in the forward pass's buffers at the end of ``params``.
    Unchecked (:func:`tree_kinematics` checks).
    """
    n = q.shape[0]
    fixed, axis, prismatic, J6, T = unpack_tree(params, n)
    w = tree_pass(q, fixed, axis, prismatic, T, J6, J_out, grad_out, axes, points, basis)
    for r in range(3):
        x_out[r] = T[r, 3]
        for c in range(3):
            R_out[r, c] = T[r, c]
    return w


@jit()
def tree_kinematics(q, params, buf):
    """:func:`tree_fk_jac_grad` on the packed layouts of :func:`unpack_tree` and
    :func:`unpack_buffer`; returns ``w``, or ``nan`` (buffer untouched) if ``q`` has a
    non-finite entry or the lengths do not match ``n = len(q)``. Writes the forward pass's
    buffers at the end of ``params``: one ``params`` per thread."""
    n = q.shape[0]
    if params.shape[0] != tree_params_size(n) or buf.shape[0] != buffer_size(n):
        return np.nan
    for i in range(n):
        if not np.isfinite(q[i]):
            return np.nan
    x, J, grad, axes, points, basis = unpack_buffer(buf, n)
    R = unpack_rotation(buf, n)
    return tree_fk_jac_grad(q, params, x, J, grad, axes, points, basis, R)


@jit(inline=True)
def robot_kinematics(q, params, kind, x_out, J_out, grad_out, axes, points, basis, R_out):
    """:func:`fk_jac_grad` of a DH chain (``kind`` :data:`KIND_DH`) or
    :func:`tree_fk_jac_grad` (:data:`KIND_TREE`) into the views of :func:`unpack_buffer` and
    :func:`unpack_rotation`; returns ``w``. ``params`` may be longer than the kind's layout (the
    hot path's slot fits either); the inputs are not checked (the hot path has).
    """
    if kind == KIND_TREE:
        return tree_fk_jac_grad(q, params, x_out, J_out, grad_out, axes, points, basis, R_out)
    d, a, ca, sa, offset, modified, base, tool = unpack_params(params, q.shape[0])
    return fk_jac_grad(
        q, d, a, ca, sa, offset, modified, base, tool, x_out, J_out, grad_out, axes, points,
        basis, R_out,
    )  # fmt: skip


@jit()
def buffer_size(n):
    """Length of the kinematics buffer of :func:`unpack_buffer`: ``12 + 13 n``."""
    return 12 + 13 * n


@jit()
def fk_jac_grad_packed(q, params, buf):
    """:func:`fk_jac_grad` on the packed layouts of :func:`unpack_params` and
    :func:`unpack_buffer`; ``nan`` also if their lengths do not match ``n = len(q)``.
    """
    n = q.shape[0]
    if params.shape[0] != dh_params_size(n) or buf.shape[0] != buffer_size(n):
        return np.nan
    d, a, ca, sa, offset, modified, base, tool = unpack_params(params, n)
    x, J, grad, axes, points, basis = unpack_buffer(buf, n)
    R = unpack_rotation(buf, n)
    return fk_jac_grad(
        q, d, a, ca, sa, offset, modified, base, tool, x, J, grad, axes, points, basis, R
    )


@jit()
def tip_size(n):
    """Length of the tip buffer of :func:`tip_kinematics_packed`: ``28 + 20 n``."""
    return 16 + 7 * n + buffer_size(n)


@jit()
def unpack_tip(out, n):
    """Views ``(T, J6, grad)`` of a tip buffer (:func:`tip_size`): the tip pose (4, 4), the
    world Jacobian ``[J_v; J_ω]`` (6, n) and ``∇w`` (n,); the kinematics buffer of
    :func:`unpack_buffer` follows them (a workspace)."""
    return (
        out[0:16].reshape((4, 4)),
        out[16 : 16 + 6 * n].reshape((6, n)),
        out[16 + 6 * n : 16 + 7 * n],
    )


@jit()
def tip_kinematics_packed(q, params, kind, out):
    """The tip pose, the world Jacobian and ``∇w`` of a DH chain (``kind`` :data:`KIND_DH`,
    :func:`fk_jac_grad`) or a tree chain (:data:`KIND_TREE`, :func:`tree_pass`) in one forward
    pass, into ``out`` (:func:`unpack_tip`); returns ``w``.

    ``nan`` (``out`` partly written) if ``q`` has a non-finite entry or a length that does not
    match ``params`` and ``out``. ``params`` is only read, so one chain's ``params`` may serve
    any number of threads, each with its own ``out``.
    """
    n = q.shape[0]
    size = tree_params_size(n) if kind == KIND_TREE else dh_params_size(n)
    if params.shape[0] != size or out.shape[0] != tip_size(n):
        return np.nan
    for i in range(n):
        if not np.isfinite(q[i]):
            return np.nan
    T, J6, grad = unpack_tip(out, n)
    ws = out[16 + 7 * n :]
    x, J, _, axes, points, basis = unpack_buffer(ws, n)
    if kind == KIND_TREE:
        fixed, axis, prismatic, _, _ = unpack_tree(params, n)
        return tree_pass(q, fixed, axis, prismatic, T, J6, J, grad, axes, points, basis)
    d, a, ca, sa, offset, modified, base, tool = unpack_params(params, n)
    R = unpack_rotation(ws, n)
    w = fk_jac_grad(
        q, d, a, ca, sa, offset, modified, base, tool, x, J, grad, axes, points, basis, R
    )
    for r in range(3):
        for c in range(3):
            T[r, c] = R[r, c]
        T[r, 3] = x[r]
        T[3, r] = 0.0
        for j in range(n):
            J6[r, j] = J[r, j]
            J6[3 + r, j] = axes[j, r]
    T[3, 3] = 1.0
    return w


@functools.cache
def plain_kernels() -> SimpleNamespace:
    """Every kernel of this module, of :mod:`qpik.compiled.dh_kernels` and of
    :mod:`qpik.compiled.tree_kernels` as plain Python, all the way down
    (:func:`qpik.compiled.jit.plain_namespace`)."""
    return plain_namespace([tree_kernels, dh_kernels, sys.modules[__name__]])
