r"""The weighted QP of one step, its progress ratio and its status, written once.

:func:`weighted_qp_kernel` is the assembly of :func:`qpik.qp.weighted_qp` (docs/design.md §4,
scaled by
:math:`\kappa = \|J\|_F^2 + \lambda^2`) for any number of task rows ``m``, an optional task
weight ``W`` and the optional task-scaling variable; :func:`progress_ratio_kernel` is
:func:`qpik.controller.task_progress_ratio`; :func:`finish_kernel` the box check, clip, active
set and status of a solved step. The compiled hot path calls them on its buffers; the general
path calls :func:`weighted_qp_matrices` and :func:`progress_ratio`, the same kernels on
numpy arrays (compiled when numba is installed, plain Python otherwise).
"""

from __future__ import annotations

import functools
import sys
from types import ModuleType, SimpleNamespace

import numpy as np

from .jit import HAVE_NUMBA, jit, plain_namespace

#: a solution component is "at a bound" within this distance [rad/s]
ACTIVE_TOL = 1e-9
#: a solver point farther than this outside the box counts as a solver failure [rad/s]
BOX_VIOLATION_TOL = 1e-6
#: a step is "unreachable" when the progress ratio is below this [1]
UNREACHABLE_RATIO = 1e-2
#: largest distance to a position limit at which a joint counts as pressed against it [rad]
PRESSED_TOL = 1e-6

# status codes of finish_kernel (>= 0: an index into (OPTIMAL, BOUND_LIMITED, UNREACHABLE))
STATUS_OPTIMAL, STATUS_BOUND_LIMITED, STATUS_UNREACHABLE = 0, 1, 2
SOLVER_FAILED = -2  # the solver failed or returned an unusable point: the general path decides


@jit()
def weighted_qp_kernel(J, u, z, damping, W, u_s, scale_weight, P, c):
    r"""Fill ``P`` and ``c`` with the scaled weighted QP; return ``κ`` [m²].

    .. math::

        P = (J^T W J + \lambda^2 I)/\kappa, \quad c = (-J^T W u - \lambda^2 z)/\kappa,
        \quad \kappa = \|J\|_F^2 + \lambda^2 \ (1 \text{ if } 0),

    ``J`` (m, n) [m/rad], ``u`` (m,) [m/s], ``z`` (n,) [rad/s], ``damping`` λ [m], ``W`` (m, m)
    symmetric PSD or (0, 0) for ``I``. With a task-scaling command ``u_s`` (m,) (length 0:
    none) the variable ``s`` is appended (``P`` (n+1, n+1), ``c`` (n+1,)):
    :math:`P_{:n,n} = -J^T W u_s/\kappa`, :math:`P_{nn} = (u_s^T W u_s + \mu)/\kappa`,
    :math:`c_n = (u^T W u_s - \mu)/\kappa`, :math:`\mu` = ``scale_weight`` :math:`\|u_s\|^2`.
    """
    m, n = J.shape
    unit = W.shape[0] == 0
    lam2 = damping * damping
    kappa = lam2
    for a in range(m):
        for j in range(n):
            kappa += J[a, j] * J[a, j]
    if not kappa > 0.0:
        kappa = 1.0
    scaled = u_s.shape[0] > 0
    mu = 0.0
    for j in range(n):  # P (upper triangle, mirrored), c and, with scaling, the column of s
        g, gs = 0.0, 0.0  # (J^T W u)_j, (J^T W u_s)_j
        for a in range(m):
            if unit:
                g += J[a, j] * u[a]
                if scaled:
                    gs += J[a, j] * u_s[a]
            else:
                wu, wus = 0.0, 0.0
                for b in range(m):
                    wu += W[a, b] * u[b]
                    if scaled:
                        wus += W[a, b] * u_s[b]
                g += J[a, j] * wu
                gs += J[a, j] * wus
        for k in range(j, n):
            s = 0.0
            if unit and m == 3:  # the same row sum, unrolled for the position task
                s = J[0, j] * J[0, k] + J[1, j] * J[1, k] + J[2, j] * J[2, k]
            elif unit:
                for a in range(m):
                    s += J[a, j] * J[a, k]
            else:
                for a in range(m):
                    t = 0.0
                    for b in range(m):
                        t += W[a, b] * J[b, k]
                    s += J[a, j] * t
            if j == k:
                s += lam2
            P[j, k] = s / kappa
            P[k, j] = s / kappa
        c[j] = (-g - lam2 * z[j]) / kappa
        if scaled:
            P[j, n] = -gs / kappa
            P[n, j] = P[j, n]
    if scaled:
        uwu, uwus = 0.0, 0.0  # u_s^T W u_s, u^T W u_s
        for a in range(m):
            mu += u_s[a] * u_s[a]
            if unit:
                uwu += u_s[a] * u_s[a]
                uwus += u[a] * u_s[a]
            else:
                t = 0.0
                for b in range(m):
                    t += W[a, b] * u_s[b]
                uwu += u_s[a] * t
                uwus += u[a] * t
        mu *= scale_weight
        P[n, n] = (uwu + mu) / kappa
        c[n] = (uwus - mu) / kappa
    return kappa


@jit()
def progress_ratio_kernel(J, u, q, q_min, q_max, margin):
    r"""The progress ratio of :func:`qpik.controller.task_progress_ratio`:
    :math:`\rho = \|P J^T u\| / (\|J\|_F \|u\|)`, the joints pressed against a position limit
    (within ``margin`` [rad], ``min(a_max dt², PRESSED_TOL)``, in the direction ``Jᵀu`` asks
    for) zeroed; 1 for ``u = 0``, 0 for ``J = 0``. ``J`` (m, n), ``u`` (m,).
    """
    m = J.shape[0]
    nu2 = 0.0
    for a in range(m):
        nu2 += u[a] * u[a]
    nu = np.sqrt(nu2)
    if nu == 0.0:
        return 1.0
    nj2 = 0.0
    g2 = 0.0
    for j in range(J.shape[1]):
        col = 0.0
        g = 0.0
        for a in range(m):
            col += J[a, j] * J[a, j]
            g += J[a, j] * u[a]
        nj2 += col
        pressed = (g > 0.0 and q[j] >= q_max[j] - margin[j]) or (
            g < 0.0 and q[j] <= q_min[j] + margin[j]
        )
        if not pressed:
            g2 += g * g
    nj = np.sqrt(nj2)
    if nj == 0.0:
        return 0.0
    return np.sqrt(g2) / (nj * nu)


@jit()
def finish_kernel(xs, lo, hi, v, active, ratio):
    """A solved step: the status code, or :data:`SOLVER_FAILED` if the solver's point ``xs``
    (n,) is not finite or lies farther than :data:`BOX_VIOLATION_TOL` outside ``[lo, hi]``.

    Fills ``v`` (n,) with ``xs`` clipped into the box and ``active`` (n,) with 1.0 where ``v``
    is within :data:`ACTIVE_TOL` of an edge; the status is UNREACHABLE if ``ratio`` is below
    :data:`UNREACHABLE_RATIO`, else BOUND_LIMITED if a joint is active, else OPTIMAL.
    """
    n = v.shape[0]
    for i in range(n):
        if not np.isfinite(xs[i]):
            return SOLVER_FAILED
        if xs[i] < lo[i] - BOX_VIOLATION_TOL or xs[i] > hi[i] + BOX_VIOLATION_TOL:
            return SOLVER_FAILED
    any_active = clip_active(xs, lo, hi, v, active)
    return status_code(ratio < UNREACHABLE_RATIO, any_active, 1.0)


@jit()
def clip_active(xs, lo, hi, v, active):
    """``v`` (n,) ``xs`` clipped into ``[lo, hi]`` and ``active`` (n,) 1.0 where ``v`` is within
    :data:`ACTIVE_TOL` of an edge, else 0.0; whether any joint is active."""
    any_active = False
    for i in range(v.shape[0]):
        vi = min(max(xs[i], lo[i]), hi[i])
        v[i] = vi
        act = vi <= lo[i] + ACTIVE_TOL or vi >= hi[i] - ACTIVE_TOL
        active[i] = 1.0 if act else 0.0
        any_active = any_active or act
    return any_active


@jit()
def all_finite(x):
    """Whether every entry of ``x`` (1-d) is finite."""
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return True


@jit()
def status_code(unreachable, any_active, scale):
    """The status of a solved step (no fallback): UNREACHABLE if the task is not achievable
    to first order, else BOUND_LIMITED if a joint is at a bound or the task is scaled
    (``scale < 1 − 1e-9``), else OPTIMAL."""
    if unreachable:
        return STATUS_UNREACHABLE
    if any_active or scale < 1.0 - 1e-9:
        return STATUS_BOUND_LIMITED
    return STATUS_OPTIMAL


@functools.cache
def plain_run() -> SimpleNamespace:
    """This module's kernels as plain Python (the compiled run, uncompiled)."""
    return plain_namespace([sys.modules[__name__]])


def _kernels() -> ModuleType | SimpleNamespace:
    return sys.modules[__name__] if HAVE_NUMBA else plain_run()


_NO_W = np.zeros((0, 0))
_NONE = np.zeros(0)


def weighted_qp_matrices(
    J: np.ndarray,
    u: np.ndarray,
    z: np.ndarray,
    damping: float,
    *,
    W: np.ndarray | None = None,
    u_scalable: np.ndarray | None = None,
    scale_weight: float = 1e-5,
) -> tuple[np.ndarray, np.ndarray]:
    """``(P, c)`` of :func:`weighted_qp_kernel` as new arrays (the general path's entry).

    ``J`` (m, n), ``u`` (m,), ``z`` (n,), ``W`` (m, m) or None, ``u_scalable`` (m,) or None;
    ``P`` (n, n) and ``c`` (n,), or (n+1, n+1) and (n+1,) with task scaling.
    """
    n = J.shape[1]
    size = n if u_scalable is None else n + 1
    P, c = np.empty((size, size)), np.empty(size)
    _kernels().weighted_qp_kernel(
        np.ascontiguousarray(J, dtype=float),
        np.ascontiguousarray(u, dtype=float),
        np.ascontiguousarray(z, dtype=float),
        float(damping),
        _NO_W if W is None else np.ascontiguousarray(W, dtype=float),
        _NONE if u_scalable is None else np.ascontiguousarray(u_scalable, dtype=float),
        float(scale_weight),
        P,
        c,
    )
    return P, c


def progress_ratio(
    J: np.ndarray, u: np.ndarray, q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray, margin
) -> float:
    """:func:`progress_ratio_kernel` on numpy arrays (the general path's entry); ``margin``
    (n,) [rad] is ``min(a_max dt², PRESSED_TOL)``."""
    return float(
        _kernels().progress_ratio_kernel(
            np.ascontiguousarray(J, dtype=float),
            np.ascontiguousarray(u, dtype=float),
            np.ascontiguousarray(q, dtype=float),
            np.ascontiguousarray(q_min, dtype=float),
            np.ascontiguousarray(q_max, dtype=float),
            np.ascontiguousarray(margin, dtype=float),
        )
    )
