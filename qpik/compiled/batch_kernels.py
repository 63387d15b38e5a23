"""The batched kernels of :mod:`qpik.batch`: per-arm kinematics and DLS steps over many
states, in parallel (``prange``), from the kernels of :mod:`qpik._kernels`."""

from __future__ import annotations

from .._kernels import chain_frames, dls_kernel, jacobian, prange
from .jit import jit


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
    into ``V`` (N, n), in parallel; ``X, J, axes, points, R`` as in
    :func:`batch_kinematics_kernel`.
    """
    for i in prange(Q.shape[0]):
        chain_frames(
            Q[i], d, a, cos_alpha, sin_alpha, offset, modified, base, tool, axes[i], points[i],
            X[i], R[i],
        )  # fmt: skip
        jacobian(axes[i], points[i], X[i], J[i])
        dls_kernel(J[i], U[i], damping, Z[i], V[i])
