r"""The strict priority cascade's formulas (:mod:`qpik.hierarchy`), written once.

A lower stage solves in ``v = v̄ + N y`` (:class:`qpik.qp.Subspace`):

* :func:`keep_kernel`: ``N`` and the slab half-widths from the SVD of the stacked upper rows
  (:func:`qpik.qp.keep_levels`);
* :func:`project_kernel`: the stage's task in ``y`` (``A N``, ``b − A v̄``, ``Nᵀ(z − v̄)``),
  whose ``P, c`` come from :func:`~qpik.compiled.qp_kernels.weighted_qp_kernel`;
* :func:`stage_rows_kernel`: the box and the user rows as rows on ``y``, the fixed ones dropped
  and the others normalised, and the box of ``y`` (:func:`qpik.qp.level_qp`);
* :func:`center_is_optimal_kernel`: the KKT check at ``y = 0`` by non-negative least squares
  (:func:`nnls_kernel`, Lawson–Hanson) (:func:`qpik.hierarchy.center_is_optimal`);
* :func:`lift_kernel` and :func:`snap_kernel`: ``v̄ + N y``, and the solution put exactly on
  the box edges it is within ``ACTIVE_TOL`` of.

The compiled strict steps (:mod:`qpik.compiled.general_kernels`: the ``u`` form's task, then
``z``; :mod:`qpik.compiled.levels_kernels`: any number of levels) run them compiled on their
buffers; :mod:`qpik.qp` and :mod:`qpik.hierarchy` call the same kernels on numpy arrays
(compiled when numba is installed, plain Python otherwise: :func:`kernels`). A kernel given
buffers wider than the stage (``N`` of ``n`` columns when ``d < n`` directions are kept) pads
them with zero columns and with rows that cannot bind, so a fixed-size QP solves the same
stage.
"""

from __future__ import annotations

import functools
import sys
from types import ModuleType, SimpleNamespace

import numpy as np

from . import linalg
from .jit import HAVE_NUMBA, jit, plain_namespace
from .linalg import jacobi_sweeps, lstsq_columns
from .qp_kernels import ACTIVE_TOL

#: ``τ`` [row units]: how much a stage may move the levels above along a weak direction
TASK_TOL = 1e-8
#: narrowest slab ``|V_j^T (v − v̄)| ≤ τ/σ_j`` [rad/s] kept as a slab; narrower ones are fixed
SLAB_WIDTH = 1e-6
#: ``ε`` [row units] of the stages below the first, at least (:mod:`qpik.hierarchy`)
LOWER_REGULARIZATION = 1e-4
#: a stage row is active at ``y = 0`` when its bound is within this of 0 [rad/s]
ACTIVE_ROW_TOL = 1e-12
#: relative KKT residual [1] below which ``y = 0`` solves a stage (scaled objective, O(1))
KKT_TOL = 1e-9
#: a row of ``N`` (or ``G N``) below this is fixed by the upper levels [1]: ``‖y‖ ≤ 2``-ish
#: rad/s moves it by ``< 1e-9`` rad/s, far inside the box tolerance
FIXED_ROW_TOL = 1e-10
#: the bound of a padding row [row units]: it cannot bind
PAD_BOUND = 1e30
_EPS = float(np.finfo(float).eps)


@jit()
def right_singular_kernel(a, V, sig):
    r"""The right singular vectors and values of ``a`` (k, n): :math:`a = U \Sigma V^T`, ``V``
    (n, n) orthogonal, ``sig`` (n,) the :math:`\sigma_j` (unsorted), 0 past the rank.

    :func:`~qpik.compiled.linalg.jacobi_sweeps` on the columns of :math:`B = a V` (``V`` from
    ``I``) when ``k ≥ n``: :math:`\sigma_j = \|b_j\|`. With fewer rows, on the rows of ``a`` instead
    (:math:`U^T a = \Sigma V^T`, shorter vectors, no ``V`` to rotate): the rows of norm above
    :math:`10^{-15}\|a\|_F`, normalised, are the ``V_j`` with :math:`\sigma_j` their norms,
    and the null space is completed by pivoted Gram–Schmidt (twice) on the unit vectors,
    :math:`\sigma_j = 0`.
    """
    k, n = a.shape
    b = np.empty((k, n))
    for i in range(k):
        for j in range(n):
            b[i, j] = a[i, j]
    if k >= n:
        for i in range(n):
            for j in range(n):
                V[i, j] = 1.0 if i == j else 0.0
        jacobi_sweeps(b, V, False)
        for j in range(n):
            s2 = 0.0
            for i in range(k):
                s2 += b[i, j] * b[i, j]
            sig[j] = np.sqrt(s2)
        return
    tiny = jacobi_sweeps(b, V[:, :0], True)
    d = 0
    for p in range(k):
        s2 = 0.0
        for i in range(n):
            s2 += b[p, i] * b[p, i]
        if s2 > tiny:
            s = np.sqrt(s2)
            for i in range(n):
                V[i, d] = b[p, i] / s
            sig[d] = s
            d += 1
    r = np.empty(n)
    while d < n:  # the unit vector farthest from the span so far, orthogonalised twice
        best, pick = -1.0, 0
        for e in range(n):
            rest = 1.0
            for j in range(d):
                rest -= V[e, j] * V[e, j]
            if rest > best:
                best, pick = rest, e
        for i in range(n):
            r[i] = 1.0 if i == pick else 0.0
        for _twice in range(2):
            for j in range(d):
                t = 0.0
                for i in range(n):
                    t += V[i, j] * r[i]
                for i in range(n):
                    r[i] -= t * V[i, j]
        s2 = 0.0
        for i in range(n):
            s2 += r[i] * r[i]
        s = np.sqrt(s2)
        for i in range(n):
            V[i, d] = r[i] / s
        sig[d] = 0.0
        d += 1


@jit()
def keep_kernel(a, lo, hi, task_tol, min_width, N, width):
    r"""The directions the stacked upper rows ``a`` (k, n) leave through the box ``[lo, hi]``.

    With :math:`a = U \Sigma V^T` (:func:`right_singular_kernel`: full ``V``,
    :math:`\sigma_j \approx 0` past the rank) and
    :math:`s_j = |V_j|^T \min(v_{hi} - v_{lo}, 10^{300})`, direction ``j`` has the half-width
    :math:`w_j = \tau/\sigma_j` (``task_tol`` τ), :math:`w_j = \infty` when
    :math:`\tau/\sigma_j \ge s_j` or :math:`\sigma_j = 0`; it is kept when
    :math:`w_j \ge` ``min_width`` [rad/s]. Writes the kept ``V_j`` as the first ``d`` columns
    of ``N`` (n, ≥ d) (zeros after) and their ``w_j`` to ``width[:d]``; returns ``d``.
    """
    n = a.shape[1]
    V = np.empty((n, n))
    sig = np.empty(n)
    right_singular_kernel(a, V, sig)
    d = 0
    for j in range(n):
        span = 0.0
        for i in range(n):
            span += abs(V[i, j]) * min(hi[i] - lo[i], 1e300)
        w = task_tol / sig[j] if sig[j] > 0.0 else np.inf
        if w >= span:
            w = np.inf
        if w >= min_width:
            for i in range(n):
                N[i, d] = V[i, j]
            width[d] = w
            d += 1
    for j in range(d, N.shape[1]):
        for i in range(n):
            N[i, j] = 0.0
    return d


@jit()
def project_kernel(A, b, N, center, z, aN, r, zy):
    r"""A stage's task in ``y``: :math:`A N` (m, d) into ``aN``, :math:`b - A\bar v` (m,) into
    ``r``, :math:`N^T(z - \bar v)` (d,) into ``zy``; ``A`` (m, n), ``N`` (n, d), ``center``
    :math:`\bar v` and ``z`` (n,) [rad/s]."""
    m, n = A.shape
    d = N.shape[1]
    for a in range(m):
        t = b[a]
        for i in range(n):
            t -= A[a, i] * center[i]
        r[a] = t
        for j in range(d):
            s = 0.0
            for i in range(n):
                s += A[a, i] * N[i, j]
            aN[a, j] = s
    for j in range(d):
        s = 0.0
        for i in range(n):
            s += N[i, j] * (z[i] - center[i])
        zy[j] = s


@jit()
def stage_rows_kernel(N, d, half_width, center, lo, hi, G, h, h_lo, rows, r_hi, r_lo, y_lo, y_hi):
    r"""The rows of a stage on ``y`` (``v = v̄ + N y``); returns how many are live.

    The rows :math:`v_{lo} - \bar v \le N y \le v_{hi} - \bar v` and
    :math:`h_{lo} - G\bar v \le G N y \le h - G \bar v` (``h_lo`` of length 0: :math:`-\infty`),
    of ``N`` (n, ≥ d) and ``G`` (p, n), in that order; a row of norm ``≤``
    :data:`FIXED_ROW_TOL` (which ``y`` cannot move: met at ``y = 0``) is dropped, the others
    divided by their norm and written first to ``rows`` (n + p, ≥ d) [1], ``r_hi``, ``r_lo``
    (n + p,) [rad/s]; after them padding rows ``e_0`` with bounds ``±``:data:`PAD_BOUND`.
    ``y_lo, y_hi`` (≥ d,): ``∓ min(half_width, 2‖min(v_hi − v_lo, 1e150)‖ + 1)`` [rad/s], the
    cap (which cannot bind: ``‖y‖ = ‖v − v̄‖``) for padding directions too.
    """
    n = N.shape[0]
    p = G.shape[0]
    cols = rows.shape[1]
    s = 0.0
    for i in range(n):
        e = min(hi[i] - lo[i], 1e150)
        s += e * e
    reach = 2.0 * np.sqrt(s) + 1.0
    for j in range(y_lo.shape[0]):
        w = min(half_width[j], reach) if j < d else reach
        y_lo[j], y_hi[j] = -w, w
    count = 0
    for i in range(n + p):
        norm2 = 0.0
        for j in range(d):
            if i < n:
                g = N[i, j]
            else:
                g = 0.0
                for k in range(n):
                    g += G[i - n, k] * N[k, j]
            rows[count, j] = g
            norm2 += g * g
        norm = np.sqrt(norm2)
        if not norm > FIXED_ROW_TOL:
            continue
        if i < n:
            up, down = hi[i] - center[i], lo[i] - center[i]
        else:
            gv = 0.0
            for k in range(n):
                gv += G[i - n, k] * center[k]
            up = h[i - n] - gv
            down = h_lo[i - n] - gv if h_lo.shape[0] > 0 else -np.inf
        for j in range(d):
            rows[count, j] /= norm
        for j in range(d, cols):
            rows[count, j] = 0.0
        r_hi[count], r_lo[count] = up / norm, down / norm
        count += 1
    for i in range(count, rows.shape[0]):
        for j in range(cols):
            rows[i, j] = 1.0 if j == 0 else 0.0
        r_hi[i], r_lo[i] = PAD_BOUND, -PAD_BOUND
    return count


@jit()
def nnls_kernel(A, b, x):
    r"""Non-negative least squares :math:`\min_{x \ge 0} \|A x - b\|` (Lawson–Hanson).

    ``A`` (m, k), ``b`` (m,); fills ``x`` (k,) and returns :math:`\|A x - b\|`. The passive set
    grows by the largest entry of the dual :math:`w = A^T(b - A x)` above
    :math:`10\,\epsilon \max(m, k) \|A\|_1`, each least-squares solve on it (``lstsq``)
    stepping back to the feasible segment's end when an entry is not positive; at most
    ``3 k`` solves (scipy's default), the point so far returned after that. The solves are
    :func:`~qpik.compiled.linalg.lstsq_columns` (the minimum-norm solution, no LAPACK).
    """
    m, k = A.shape
    for j in range(k):
        x[j] = 0.0
    norm1 = 0.0
    for j in range(k):
        col = 0.0
        for i in range(m):
            col += abs(A[i, j])
        norm1 = max(norm1, col)
    tol = 10.0 * _EPS * max(m, k) * norm1
    passive = np.zeros(k, dtype=np.bool_)
    blocked = np.zeros(k, dtype=np.bool_)
    s = np.zeros(k)
    resid = np.empty(m)
    cols = np.empty(k, dtype=np.int64)  # the passive columns, for the least-squares solves
    U, V, sq, sol = np.empty((m, k)), np.empty((k, k)), np.empty(k), np.empty(k)
    solves = 0
    while solves < 3 * k:
        for i in range(m):  # the residual and the dual at x
            t = b[i]
            for j in range(k):
                t -= A[i, j] * x[j]
            resid[i] = t
        best, pick = tol, -1
        for j in range(k):
            if passive[j] or blocked[j]:
                continue
            w = 0.0
            for i in range(m):
                w += A[i, j] * resid[i]
            if w > best:
                best, pick = w, j
        if pick < 0:
            break
        passive[pick] = True
        while solves < 3 * k:
            solves += 1
            size = 0
            for j in range(k):
                if passive[j]:
                    cols[size] = j
                    size += 1
            lstsq_columns(A, b, cols[:size], U, V, sq, sol)
            c = 0
            for j in range(k):
                s[j] = 0.0
                if passive[j]:
                    s[j] = sol[c]
                    c += 1
            if s[pick] <= 0.0 and x[pick] == 0.0:  # the entering column cannot help: skip it
                passive[pick] = False
                blocked[pick] = True
                break
            alpha = 2.0
            for j in range(k):
                if passive[j] and s[j] <= 0.0:
                    alpha = min(alpha, x[j] / (x[j] - s[j]))
            if alpha > 1.0:  # every passive entry positive: accept s
                for j in range(k):
                    x[j] = s[j]
                for j in range(k):
                    blocked[j] = False
                break
            for j in range(k):
                x[j] += alpha * (s[j] - x[j])
                if passive[j] and x[j] <= tol:
                    passive[j] = False
                    x[j] = 0.0
    r2 = 0.0
    for i in range(m):
        t = b[i]
        for j in range(k):
            t -= A[i, j] * x[j]
        r2 += t * t
    return np.sqrt(r2)


@jit()
def center_is_optimal_kernel(rows, r_hi, r_lo, c):
    r"""Whether ``y = 0`` satisfies the KKT conditions of :math:`\min \tfrac12 y^T P y + c^T y`
    under the rows ``r_lo ≤ rows y ≤ r_hi`` (count, d) active there.

    The rows with :math:`|r_{hi,i}| \le` :data:`ACTIVE_ROW_TOL` (set ``U``) or
    :math:`|r_{lo,i}| \le` :data:`ACTIVE_ROW_TOL` (set ``L``):
    :math:`c = -\sum_U \mu_i g_i + \sum_L \nu_i g_i`, ``μ, ν ≥ 0``, solved by
    :func:`nnls_kernel`, holds to :math:`\text{KKT\_TOL}\,(1 + \|c\|)`.
    """
    count, d = rows.shape
    k = 0
    for i in range(count):
        k += abs(r_hi[i]) <= ACTIVE_ROW_TOL
        k += abs(r_lo[i]) <= ACTIVE_ROW_TOL
    if k == 0:
        return False
    normals = np.empty((d, k))
    col = 0
    for i in range(count):  # the upper rows first, then the lower ones
        if abs(r_hi[i]) <= ACTIVE_ROW_TOL:
            for j in range(d):
                normals[j, col] = -rows[i, j]
            col += 1
    for i in range(count):
        if abs(r_lo[i]) <= ACTIVE_ROW_TOL:
            for j in range(d):
                normals[j, col] = rows[i, j]
            col += 1
    cc = np.empty(d)
    norm2 = 0.0
    for j in range(d):
        cc[j] = c[j]
        norm2 += c[j] * c[j]
    residual = nnls_kernel(normals, cc, np.empty(k))
    return residual <= KKT_TOL * (1.0 + np.sqrt(norm2))


@jit()
def lift_kernel(center, N, y, v):
    r"""``v`` (n,) :math:`= \bar v + N y` [rad/s], ``N`` (n, d), ``y`` (d,)."""
    n, d = N.shape
    for i in range(n):
        t = center[i]
        for j in range(d):
            t += N[i, j] * y[j]
        v[i] = t


@jit()
def snap_kernel(v, lo, hi, out):
    """``v`` clipped into ``[lo, hi]`` and put exactly on the edges it is within
    ``ACTIVE_TOL`` of, into ``out`` (n,) [rad/s]: the next stage's rows ``v_lo − v̄ ≤ N y``
    then have exact zeros for the active joints, instead of rounding noise."""
    for i in range(v.shape[0]):
        x = min(max(v[i], lo[i]), hi[i])
        if x <= lo[i] + ACTIVE_TOL:
            x = lo[i]
        if x >= hi[i] - ACTIVE_TOL:
            x = hi[i]
        out[i] = x


@jit()
def in_box_kernel(v, lo, hi, tol):
    """``lo − tol ≤ v ≤ hi + tol`` element-wise (``JointBox.contains``)."""
    for i in range(v.shape[0]):
        if not (v[i] >= lo[i] - tol and v[i] <= hi[i] + tol):
            return False
    return True


@functools.cache
def plain_run() -> SimpleNamespace:
    """This module's kernels as plain Python (the compiled run, uncompiled)."""
    return plain_namespace([sys.modules[__name__], linalg])


def kernels() -> ModuleType | SimpleNamespace:
    """The kernels :mod:`qpik.qp` and :mod:`qpik.hierarchy` call: compiled when numba is
    installed, else :func:`plain_run`."""
    return sys.modules[__name__] if HAVE_NUMBA else plain_run()
