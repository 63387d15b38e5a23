"""The batched kernels of :mod:`qpik.batch`: per-arm kinematics and DLS steps over many
states, in parallel (``prange``), from the kernels of :mod:`qpik.compiled.dh_kernels`; the pose
closed form (6 rows, :func:`pose_dls`) is written here once and runs compiled per arm and plain on
arrays with a trailing batch axis (:func:`plain_batch_kernels`)."""

from __future__ import annotations

import functools
import sys
from types import SimpleNamespace

import numpy as np

from . import dh_kernels
from .dh_kernels import chain_frames, dls_kernel, jacobian, prange
from .jit import jit, plain_namespace


# --------------------------------------------------------------------------- batch (parallel)
@jit(parallel=True)
def batch_kinematics_kernel(
    Q, d, a, cos_alpha, sin_alpha, offset, modified, base, tool, X, J, axes, points, R
):
    """Per-arm :func:`chain_frames` and :func:`jacobian` over ``Q`` (N, n), in parallel.

    Outputs ``X`` (N, 3), ``J`` (N, 3, n), tool orientations ``R`` (N, 3, 3); workspaces
    ``axes, points`` (N, n, 3).
    """
    for i in prange(Q.shape[0]):
        chain_frames(
            Q[i], d, a, cos_alpha, sin_alpha, offset, modified, base, tool, axes[i], points[i],
            X[i], R[i],
        )  # fmt: skip
        jacobian(axes[i], points[i], X[i], J[i])


@jit(parallel=True)
def batch_dls_kernel(
    Q,
    d,
    a,
    cos_alpha,
    sin_alpha,
    offset,
    modified,
    base,
    tool,
    U,
    damping,
    Z,
    V,
    X,
    J,
    axes,
    points,
    R,
):
    """Per-arm kinematics and :func:`dls_kernel` over ``Q`` (N, n), ``U`` (N, 3), ``Z`` (N, n)
    into ``V`` (N, n), in parallel.

    The arms are split into ``C = X.shape[0]`` contiguous chunks (:func:`chunk_count`), one
    ``prange`` iteration each, with its own workspaces ``X`` (C, 3), ``J`` (C, 3, n),
    ``axes, points`` (C, n, 3), ``R`` (C, 3, 3), reused arm after arm (no per-arm buffers).
    """
    N, C = Q.shape[0], X.shape[0]
    for c in prange(C):
        x, Jc, ax, pt, Rc = X[c], J[c], axes[c], points[c], R[c]
        for i in range(c * N // C, (c + 1) * N // C):
            chain_frames(
                Q[i], d, a, cos_alpha, sin_alpha, offset, modified, base, tool, ax, pt, x, Rc
            )
            jacobian(ax, pt, x, Jc)
            dls_kernel(Jc, U[i], damping, Z[i], V[i])


def chunk_count(N: int) -> int:
    """Chunks (and workspaces) of the batched steps for ``N`` arms: 4 per numba thread, so
    that the threads share the work evenly, and at most ``N``."""
    threads = dh_kernels.numba.get_num_threads() if dh_kernels.numba is not None else 1
    return max(1, min(N, 4 * threads))


# --------------------------------------------------------------------------- pose (6 rows)
@jit()
def pose_jacobian(axes, points, x, J_out):
    """World-frame pose Jacobian ``J_out = [J_v; J_ω]`` (6, n) [m/rad; rad/rad].

    ``J_v[:, j] = z_j × (x − p_j)`` (:func:`jacobian`), ``J_ω[:, j] = z_j`` (the joint axes
    ``axes`` (n, 3), points ``points`` (n, 3), tool position ``x`` (3,) of :func:`chain_frames`).
    """
    jacobian(axes, points, x, J_out[:3])
    for j in range(axes.shape[0]):
        for r in range(3):
            J_out[3 + r, j] = axes[j, r]


@jit()
def dls_rows_kernel(J, u, damping, z, M, r, v_out):
    r"""Closed-form damped step of an ``m``-row task into ``v_out`` (n,) [rad/s].

    .. math::

        v = z + J^T (J J^T + \lambda^2 I)^{-1} (u - J z),

    :func:`qpik.dls.dls_step` for any ``m``: ``J`` (m, n), ``u`` (m,), ``damping`` λ ``> 0``,
    ``z`` (n,). The m x m system is solved by Cholesky ``L Lᵀ`` in the workspace ``M`` (m, m)
    (lower triangle), ``r`` (m,) holding ``u − J z`` and then the solution: error
    ~ ε κ(J Jᵀ + λ² I). Every update creates its value (no in-place ``+=``), so that the same
    source runs on arrays with a trailing batch axis.
    """
    m, n = J.shape[0], J.shape[1]
    lam2 = damping * damping
    for i in range(m):
        s = u[i]
        for k in range(n):
            s = s - J[i, k] * z[k]
        r[i] = s
        for j in range(i + 1):
            s = lam2 if i == j else 0.0
            for k in range(n):
                s = s + J[i, k] * J[j, k]
            M[i, j] = s
    for j in range(m):  # M = L Lᵀ, L over the lower triangle
        s = M[j, j]
        for k in range(j):
            s = s - M[j, k] * M[j, k]
        M[j, j] = np.sqrt(s)
        for i in range(j + 1, m):
            s = M[i, j]
            for k in range(j):
                s = s - M[i, k] * M[j, k]
            M[i, j] = s / M[j, j]
    for i in range(m):  # L w = r
        s = r[i]
        for k in range(i):
            s = s - M[i, k] * r[k]
        r[i] = s / M[i, i]
    for i in range(m - 1, -1, -1):  # Lᵀ y = w
        s = r[i]
        for k in range(i + 1, m):
            s = s - M[k, i] * r[k]
        r[i] = s / M[i, i]
    for k in range(n):
        s = z[k]
        for i in range(m):
            s = s + J[i, k] * r[i]
        v_out[k] = s


@jit()
def pose_dls(q, d, a, cos_alpha, sin_alpha, offset, modified, base, tool, u, damping, z, v_out,
             x, R, J, axes, points, M, r):  # fmt: skip
    """One arm's pose closed form: :func:`chain_frames`, :func:`pose_jacobian` into ``J``
    (6, n) and :func:`dls_rows_kernel` with ``u`` (6,) [m/s; rad/s] into ``v_out`` (n,);
    ``x`` (3,), ``R`` (3, 3) the tool's position and orientation, ``axes, points`` (n, 3),
    ``M`` (6, 6), ``r`` (6,) workspaces."""
    chain_frames(q, d, a, cos_alpha, sin_alpha, offset, modified, base, tool, axes, points, x, R)
    pose_jacobian(axes, points, x, J)
    dls_rows_kernel(J, u, damping, z, M, r, v_out)


@jit(parallel=True)
def batch_pose_dls_kernel(Q, d, a, cos_alpha, sin_alpha, offset, modified, base, tool, U,
                          damping, Z, V, X, R, J, axes, points, M, r):  # fmt: skip
    """:func:`pose_dls` over ``Q`` (N, n), ``U`` (N, 6), ``Z`` (N, n) into ``V`` (N, n), in
    parallel, in ``C = X.shape[0]`` chunks as :func:`batch_dls_kernel`, with workspaces
    ``X`` (C, 3), ``R`` (C, 3, 3), ``J`` (C, 6, n), ``axes, points`` (C, n, 3), ``M`` (C, 6, 6),
    ``r`` (C, 6)."""
    N, C = Q.shape[0], X.shape[0]
    for c in prange(C):
        for i in range(c * N // C, (c + 1) * N // C):
            pose_dls(
                Q[i], d, a, cos_alpha, sin_alpha, offset, modified, base, tool, U[i], damping,
                Z[i], V[i], X[c], R[c], J[c], axes[c], points[c], M[c], r[c],
            )  # fmt: skip


@functools.cache
def plain_batch_kernels() -> SimpleNamespace:
    """The kernels of this module and of :mod:`qpik.compiled.dh_kernels` as plain Python all the
    way down (:func:`~qpik.compiled.jit.plain_namespace`): the numpy backend of :mod:`qpik.batch`
    runs them on arrays with a trailing batch axis."""
    return plain_namespace([dh_kernels, sys.modules[__name__]])
