r"""Compiled hot path: allocation-free kinematics and closed-form DLS step (numba).

Every kernel fills caller-owned buffers and allocates nothing. With numba installed (the
``qpik[fast]`` extra) they are ``@njit(cache=True)``; without it the module still imports,
:data:`HAVE_NUMBA` is ``False`` and the same functions run as plain Python (correct, slow).
Each kernel has ``.py_func``, its un-jitted source, in both cases.

The shared pieces (:func:`chain_frames`, :func:`jacobian`, :func:`dls_kernel`) use only
``+ - * /``, ``np.cos``/``np.sin`` and indexing, so their ``.py_func`` also evaluates a whole
batch at once when every array gets a trailing batch axis (``q`` (n, N), ``axes`` (n, 3, N),
``J`` (3, n, N), ...): :mod:`qpik.batch` runs the numpy backend that way, from the same source.
Values read from arrays are therefore never updated in place (``r = r - x``, not ``r -= x``).

Forward kinematics
------------------
The frame is kept as its three axes ``c0, c1, c2`` and origin ``p`` (3-tuples). A turn of the pair
``(a, b)`` by an angle with cosine ``c`` and sine ``s`` is ``(a c + b s, b c - a s)``; then

* standard, :math:`R_z(\theta) T_z(d) T_x(a) R_x(\alpha)`: joint axis ``c2`` at ``p``;
  ``(c0, c1)`` turn by θ, ``p += a c0 + d c2``, ``(c1, c2)`` turn by α;
* modified, :math:`R_x(\alpha) T_x(a) R_z(\theta) T_z(d)`: ``(c1, c2)`` turn by α, ``p += a c0``,
  ``(c0, c1)`` turn by θ, ``p += d c2``; joint axis ``c2`` at ``p``.

``x = p + R t_tool`` and :math:`J_j = z_j \times (x - p_j)`, as in :mod:`qpik.robots.chain`.

Manipulability and its gradient
-------------------------------
Pivoted Gram–Schmidt on the rows of ``J`` gives :math:`P J = R^T Q^T` (``P`` a row permutation,
``R`` upper triangular with :math:`R_{11} \ge R_{22} \ge R_{33} \ge 0`, ``Q`` (n, 3) orthonormal).
Then :math:`w = \sqrt{\det(J J^T)} = R_{11} R_{22} R_{33}`, and with :math:`J J^T = P^T R^T R P`
and :math:`w R^{-1} = \mathrm{adj}(R)`,

.. math::

    \frac{\partial w}{\partial q_j} = w\,\mathrm{tr}\big((J J^T)^{-1} H_j J^T\big)
    = \mathrm{tr}\big(N^T H_j\big), \qquad N = P^T \mathrm{adj}(R)\, Q^T \quad (3 \times n),

which is the docs/design.md formula with the 3x3 inverse replaced by the adjugate of the triangular
factor. Forming :math:`J J^T` and its cofactor inverse would square the condition number
:math:`\kappa = \sigma_1/\sigma_3` (relative error :math:`\sim \varepsilon\kappa^2`, above 1e-12
for the κ of a few hundred that random states of the built-in arms reach); the factor form has
error :math:`\sim \varepsilon\kappa` at the same cost.
With :math:`H_j[:, k] = z_{\min(j,k)} \times J_{\max(j,k)}` and the triple product, the contraction
is O(n) instead of O(n²):

.. math::

    \frac{\partial w}{\partial q_j} = z_j \cdot \sum_{k \ge j} J_k \times N_k
    + J_j \cdot \sum_{k < j} N_k \times z_k .

Singular configurations
-----------------------
``adj(R)`` has no division, so :math:`\nabla w` stays finite; only the unit rows of ``Q`` need
care, and they are handled at the rank decisions :math:`R_{kk} \le` :data:`RANK_TOL` :math:`R_{11}`:

* rank 2 (:math:`R_{33}` below the threshold, e.g. the stretched paper arm): ``w`` is still
  :math:`R_{11} R_{22} R_{33}` (continuous, 0 at the singularity), but the direction of the
  residual row is rounding noise, so ``q3`` is replaced by a deterministic unit vector orthogonal
  to ``q1, q2``, i.e. in the null space of ``J``. Then ``N = c q3ᵀ`` with ``c = P^T adj(R)[:, 2]``
  (:math:`\lVert c \rVert = \sigma_1\sigma_2`, ``c`` along the lost task direction) and
  :math:`\partial w/\partial q_j = \sigma_1 \sigma_2\, u_3^T H_j q_3`: the singular-value form of
  :mod:`qpik.robots.chain` with :math:`v_3 = q_3`. At the singularity ``w`` is a cone
  :math:`\sigma_1\sigma_2 \lVert B\,\delta q \rVert`, with no gradient; every such ``v3`` gives a
  subgradient that is an ascent direction (zero only when the cone is flat along it), so the
  null-space term keeps pushing away from the singularity instead of stalling, like the numpy
  path (whose ``v3`` is LAPACK's arbitrary null vector: the two agree off the singular set, not
  on it).
* rank ≤ 1 (:math:`R_{22}` below the threshold) or ``n < 3``: :math:`w = O(\lVert\delta q\rVert^2)`
  there (two singular values vanish), so ``w = 0`` and :math:`\nabla w = 0` exactly.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from types import FunctionType, ModuleType, SimpleNamespace
from typing import Any

import numpy as np

numba: ModuleType | None  # None without the optional extra qpik[fast]
try:
    import numba
except ImportError:
    numba = None

HAVE_NUMBA: bool = numba is not None
"""Whether the kernels are compiled (numba importable) or run as plain Python."""

RANK_TOL = 1e-12
"""``R_kk / R_11`` at or below which ``J`` is treated as rank deficient (dimensionless)."""

#: a compiled kernel (a numba dispatcher) or its plain fallback; both have ``.py_func``
Kernel = Any


def plain_kernel(fn: Kernel) -> Kernel:
    """Fallback for ``njit``: the function itself, with ``.py_func`` like a numba dispatcher."""
    fn.py_func = fn
    return fn


def jit(*, parallel: bool = False, inline: bool = False) -> Callable[[Callable[..., Any]], Kernel]:
    """``numba.njit(cache=True)`` (plain Python without numba); ``inline`` inlines the function
    into its callers at numba's IR level (small helpers taking arrays, called in loops)."""
    if numba is None:
        return plain_kernel
    # error_model="numpy": no zero-division checks (every division is guarded by the logic)
    return numba.njit(
        cache=True, parallel=parallel, error_model="numpy", inline="always" if inline else "never"
    )


prange = range if numba is None else numba.prange


@functools.cache
def plain_kernels() -> SimpleNamespace:
    """Every kernel of this module as plain Python, all the way down.

    ``kernel.py_func`` un-jits only the top level: the kernels it calls are still numba
    dispatchers. Here each function is rebuilt from its source code over a namespace in which
    every kernel name means the plain version, so nothing dispatches to numba. :mod:`qpik.batch`
    runs the batched numpy backend with these, and the tests compare them with the compiled ones.
    """
    namespace = dict(globals())
    kernels = {k: v.py_func for k, v in namespace.items() if hasattr(v, "py_func")}
    for name, fn in kernels.items():
        namespace[name] = FunctionType(fn.__code__, namespace, name, fn.__defaults__)
    return SimpleNamespace(**{name: namespace[name] for name in kernels})


# --------------------------------------------------------------------------- 3-vector helpers
@jit()
def _turn(a, b, c, s):
    """Turn the frame axes ``(a, b)`` by the angle of cosine ``c``, sine ``s``."""
    return (
        (a[0] * c + b[0] * s, a[1] * c + b[1] * s, a[2] * c + b[2] * s),
        (b[0] * c - a[0] * s, b[1] * c - a[1] * s, b[2] * c - a[2] * s),
    )


@jit()
def _axpy(p, t, v):
    """``p + t v``."""
    return (p[0] + t * v[0], p[1] + t * v[1], p[2] + t * v[2])


@jit()
def _scale(v, t):
    """``t v``."""
    return (t * v[0], t * v[1], t * v[2])


@jit()
def cross3(a, b):
    """``a × b``."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@jit()
def dot3(a, b):
    """``a · b``."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@jit()
def _row(m, i):
    """``m[i, 0:3]`` as a tuple (works with a trailing batch axis)."""
    return (m[i, 0], m[i, 1], m[i, 2])


@jit()
def _col(m, k):
    """``m[0:3, k]`` as a tuple (works with a trailing batch axis)."""
    return (m[0, k], m[1, k], m[2, k])


@jit()
def _set_col(m, k, v):
    m[0, k] = v[0]
    m[1, k] = v[1]
    m[2, k] = v[2]


@jit()
def _set_row(m, i, v):
    m[i, 0] = v[0]
    m[i, 1] = v[1]
    m[i, 2] = v[2]


# --------------------------------------------------------------------------- kinematics
@jit()
def chain_frames(
    q, d, a, cos_alpha, sin_alpha, offset, modified, base, tool, axes, points, x_out, R_out
):
    """Forward pass: joint axes ``axes`` (n, 3), points on them ``points`` (n, 3) and the
    end-effector position ``x_out`` (3,) [m], for ``θ = q + offset`` (module docstring).
    and the tool's world orientation ``R_out`` (3, 3) ``= [c0 c1 c2] tool[:3, :3]``.
    """
    c0, c1, c2 = _col(base, 0), _col(base, 1), _col(base, 2)
    p = _col(base, 3)
    for i in range(d.shape[0]):
        theta = q[i] + offset[i]
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = cos_alpha[i], sin_alpha[i]
        if modified:
            c1, c2 = _turn(c1, c2, ca, sa)
            p = _axpy(p, a[i], c0)
            c0, c1 = _turn(c0, c1, ct, st)
            p = _axpy(p, d[i], c2)
            _set_row(axes, i, c2)
            _set_row(points, i, p)
        else:
            _set_row(axes, i, c2)
            _set_row(points, i, p)
            c0, c1 = _turn(c0, c1, ct, st)
            p = _axpy(_axpy(p, a[i], c0), d[i], c2)
            c1, c2 = _turn(c1, c2, ca, sa)
    x = _axpy(_axpy(_axpy(p, tool[0, 3], c0), tool[1, 3], c1), tool[2, 3], c2)
    x_out[0] = x[0]
    x_out[1] = x[1]
    x_out[2] = x[2]
    for k in range(3):
        _set_col(R_out, k, _axpy(_axpy(_scale(c0, tool[0, k]), tool[1, k], c1), tool[2, k], c2))


@jit()
def jacobian(axes, points, x, J_out):
    """Position Jacobian ``J_out[:, j] = z_j × (x − p_j)`` (3, n) [m/rad]."""
    for j in range(axes.shape[0]):
        p = _row(points, j)
        jj = cross3(_row(axes, j), (x[0] - p[0], x[1] - p[1], x[2] - p[2]))
        J_out[0, j] = jj[0]
        J_out[1, j] = jj[1]
        J_out[2, j] = jj[2]


# --------------------------------------------------------------------------- manipulability
@jit()
def _rowdot(m, i, k):
    s = 0.0
    for j in range(m.shape[1]):
        s += m[i, j] * m[k, j]
    return s


@jit()
def _null_completion(basis):
    """Overwrite ``basis[2]`` by a unit vector orthogonal to the orthonormal rows 0 and 1.

    ``e_k − (q1_k q1 + q2_k q2)`` for the ``k`` least covered by ``q1, q2``; its squared norm is
    ``1 − q1_k² − q2_k² ≥ 1 − 2/n > 0`` for ``n ≥ 3``.
    """
    k_min, best = 0, np.inf
    for k in range(basis.shape[1]):
        cover = basis[0, k] ** 2 + basis[1, k] ** 2
        if cover < best:
            k_min, best = k, cover
    c1, c2 = basis[0, k_min], basis[1, k_min]
    for k in range(basis.shape[1]):
        basis[2, k] = -(c1 * basis[0, k] + c2 * basis[1, k])
    basis[2, k_min] += 1.0
    norm = np.sqrt(_rowdot(basis, 2, 2))
    for k in range(basis.shape[1]):
        basis[2, k] /= norm


@jit()
def _contract_hessian(J, axes, N, grad_out):
    """``grad_out[j] = Σ_k N_k · H_j[:, k]`` with ``H_j[:, k] = z_min(j,k) × J_max(j,k)``, O(n)."""
    n = J.shape[1]
    s = (0.0, 0.0, 0.0)  # Σ_{k ≥ j} J_k × N_k
    for j in range(n - 1, -1, -1):
        c = cross3(_col(J, j), _col(N, j))
        s = (s[0] + c[0], s[1] + c[1], s[2] + c[2])
        grad_out[j] = dot3(_row(axes, j), s)
    s = (0.0, 0.0, 0.0)  # Σ_{k < j} N_k × z_k
    for j in range(n):
        grad_out[j] += dot3(_col(J, j), s)
        c = cross3(_col(N, j), _row(axes, j))
        s = (s[0] + c[0], s[1] + c[1], s[2] + c[2])


@jit()
def manipulability_gradient(J, axes, basis, grad_out):
    """Return ``w = sqrt(det(J Jᵀ))`` [m³] and fill ``grad_out`` (n,) with ``∇w`` [m³/rad].

    ``J`` (3, n), joint axes ``axes`` (n, 3), workspace ``basis`` (3, n). Pivoted Gram–Schmidt
    and the adjugate of its triangular factor; rank-deficient cases as in the module docstring.
    """
    n = J.shape[1]
    sq = (_rowdot(J, 0, 0), _rowdot(J, 1, 1), _rowdot(J, 2, 2))
    i1 = 0 if sq[0] >= sq[1] and sq[0] >= sq[2] else (1 if sq[1] >= sq[2] else 2)
    i2 = 1 if i1 == 0 else 0
    i3 = 3 - i1 - i2
    r11 = np.sqrt(sq[i1])
    if n < 3 or not r11 > 0.0:
        grad_out[:] = 0.0
        return 0.0
    for k in range(n):
        basis[0, k] = J[i1, k] / r11
    r12, r13 = 0.0, 0.0
    for k in range(n):
        r12 += basis[0, k] * J[i2, k]
        r13 += basis[0, k] * J[i3, k]
    for k in range(n):
        basis[1, k] = J[i2, k] - r12 * basis[0, k]
        basis[2, k] = J[i3, k] - r13 * basis[0, k]
    n2, n3 = _rowdot(basis, 1, 1), _rowdot(basis, 2, 2)
    if n3 > n2:  # pivot: the row with the larger residual goes second
        for k in range(n):
            basis[1, k], basis[2, k] = basis[2, k], basis[1, k]
        i2, i3, r12, r13, n2 = i3, i2, r13, r12, n3
    r22 = np.sqrt(n2)
    if r22 <= RANK_TOL * r11:
        grad_out[:] = 0.0
        return 0.0
    for k in range(n):
        basis[1, k] /= r22
    r23 = _rowdot(basis, 1, 2)
    for k in range(n):
        basis[2, k] -= r23 * basis[1, k]
    r33 = np.sqrt(_rowdot(basis, 2, 2))
    if r33 > RANK_TOL * r11:
        for k in range(n):
            basis[2, k] /= r33
    else:
        _null_completion(basis)
    # N = Pᵀ adj(R) Qᵀ, written over the basis rows (column by column, so in place is safe)
    a11, a12, a13 = r22 * r33, -r12 * r33, r12 * r23 - r13 * r22
    a22, a23, a33 = r11 * r33, -r11 * r23, r11 * r22
    for k in range(n):
        q1, q2, q3 = basis[0, k], basis[1, k], basis[2, k]
        basis[i1, k] = a11 * q1 + a12 * q2 + a13 * q3
        basis[i2, k] = a22 * q2 + a23 * q3
        basis[i3, k] = a33 * q3
    _contract_hessian(J, axes, basis, grad_out)
    return r11 * r22 * r33


@jit()
def fk_jac_grad(
    q,
    d,
    a,
    cos_alpha,
    sin_alpha,
    offset,
    modified,
    base,
    tool,
    x_out,
    J_out,
    grad_out,
    axes,
    points,
    basis,
    R_out,
):
    """Fill ``x_out`` (3,) [m], ``J_out`` (3, n) [m/rad], ``grad_out`` (n,) [m³/rad]; return ``w``.

    Parameters
    ----------
    q : (n,) joint angles [rad]
    d, a : (n,) DH lengths [m]
    cos_alpha, sin_alpha : (n,) cosine and sine of the DH twists ``alpha`` (fixed per chain, so
        computed once rather than every call)
    offset : (n,) joint offsets [rad], ``θ = q + offset``
    modified : bool, ``True`` for the modified (Craig) convention
    base, tool : (4, 4) fixed transforms
    x_out, J_out, grad_out : output buffers
    axes, points : (n, 3) workspaces (joint axes and points on them, valid after the call)
    basis : (3, n) workspace
    R_out : (3, 3) output: the tool's world orientation (its columns: the tool frame's axes)

    Returns ``nan`` (outputs untouched) if ``q`` has a non-finite entry or not ``n`` entries.
    Buffer shapes are not checked: :class:`CompiledKinematics` owns matching ones.
    """
    if q.shape[0] != d.shape[0]:
        return np.nan
    for i in range(q.shape[0]):
        if not np.isfinite(q[i]):
            return np.nan
    chain_frames(
        q, d, a, cos_alpha, sin_alpha, offset, modified, base, tool, axes, points, x_out, R_out
    )
    jacobian(axes, points, x_out, J_out)
    return manipulability_gradient(J_out, axes, basis, grad_out)


# --------------------------------------------------------------------------- DLS step
@jit()
def _solve_spd3(m00, m01, m02, m11, m12, m22, r0, r1, r2):
    """Solve ``M y = r`` for symmetric positive definite 3x3 ``M`` by ``L D Lᵀ``."""
    l10 = m01 / m00
    l20 = m02 / m00
    d1 = m11 - l10 * m01
    e21 = m12 - l20 * m01
    l21 = e21 / d1
    d2 = m22 - l20 * m02 - l21 * e21
    y1 = r1 - l10 * r0
    y2 = r2 - l20 * r0 - l21 * y1
    x2 = y2 / d2
    x1 = y1 / d1 - l21 * x2
    x0 = r0 / m00 - l10 * x1 - l20 * x2
    return x0, x1, x2


@jit()
def dls_kernel(J, u, damping, z, v_out):
    r"""Closed-form damped step into ``v_out`` (n,) [rad/s].

    .. math::

        v = J_\lambda u + (I - J_\lambda J) z = z + J^T (J J^T + \lambda^2 I)^{-1} (u - J z),

    ``J`` (3, n) [m/rad], task velocity ``u`` (3,) [m/s], ``damping`` λ [m] (``> 0``, or ``J``
    of full rank), secondary velocity ``z`` (n,) [rad/s]. ``v_out`` may be ``z`` itself.
    The 3x3 system is solved by ``L D Lᵀ``: error ~ ε κ(J Jᵀ + λ² I).
    """
    n = J.shape[1]
    lam2 = damping * damping
    m00, m11, m22 = lam2, lam2, lam2
    m01, m02, m12 = 0.0, 0.0, 0.0
    r0, r1, r2 = u[0], u[1], u[2]
    for k in range(n):
        j0, j1, j2, zk = J[0, k], J[1, k], J[2, k], z[k]
        r0, r1, r2 = r0 - j0 * zk, r1 - j1 * zk, r2 - j2 * zk
        m00, m01, m02 = m00 + j0 * j0, m01 + j0 * j1, m02 + j0 * j2
        m11, m12, m22 = m11 + j1 * j1, m12 + j1 * j2, m22 + j2 * j2
    y0, y1, y2 = _solve_spd3(m00, m01, m02, m11, m12, m22, r0, r1, r2)
    for k in range(n):
        v_out[k] = z[k] + J[0, k] * y0 + J[1, k] * y1 + J[2, k] * y2
