r"""Small dense linear algebra of the kernels, written once (compiled and plain).

* :func:`jacobi_sweeps`: one-sided Jacobi (Hestenes) orthogonalisation, the SVD of the strict
  cascade's keep rule (:mod:`qpik.compiled.strict_kernels`) and of the least-squares solve;
* :func:`lu_solve`: LU with partial pivoting, the KKT solve of the polish
  (:mod:`qpik.compiled.polish_kernels`);
* :func:`lstsq_min_norm`: the minimum-norm least-squares solution, where the LU meets an exact
  zero pivot; :func:`lstsq_columns` the same on chosen columns of a rectangular matrix (the
  least-squares solves of :func:`qpik.compiled.strict_kernels.nnls_kernel`).

Scalar loops over caller-owned arrays (no LAPACK call: a numba ``np.linalg`` call costs several
µs on these 5–14-row systems), run compiled (numba) or as plain Python.
"""

from __future__ import annotations

import numpy as np

from .jit import jit

_EPS = float(np.finfo(float).eps)


@jit()
def jacobi_sweeps(b, vecs, along_rows):
    r"""One-sided Jacobi (Hestenes): plane rotations of the rows (``along_rows``) or columns of
    ``b`` until every pair is orthogonal, :math:`|b_p^T b_q| \le 10^{-15}\|b_p\|\|b_q\|`,
    applied to the columns of ``vecs`` too (``vecs`` of 0 columns: none). A vector below
    :math:`10^{-15}\|b\|_F` (rounding) is left as it is. For the pair ``(p, q)``:
    :math:`\zeta = (\|b_q\|^2 - \|b_p\|^2)/(2 b_p^T b_q)`,
    :math:`t = \operatorname{sign}\zeta/(|\zeta| + \sqrt{1 + \zeta^2})`,
    :math:`c = 1/\sqrt{1 + t^2}`, :math:`s = c t`. At most 60 sweeps (a few suffice)."""
    rows, cols = b.shape
    count, length = (rows, cols) if along_rows else (cols, rows)
    fro2 = 0.0
    for i in range(rows):
        for j in range(cols):
            fro2 += b[i, j] * b[i, j]
    tiny = 1e-30 * fro2
    for _sweep in range(60):
        rotated = False
        for p in range(count - 1):
            for q in range(p + 1, count):
                alpha, beta, gamma = 0.0, 0.0, 0.0
                for i in range(length):
                    bp = b[p, i] if along_rows else b[i, p]
                    bq = b[q, i] if along_rows else b[i, q]
                    alpha += bp * bp
                    beta += bq * bq
                    gamma += bp * bq
                if alpha <= tiny or beta <= tiny or not abs(gamma) > 1e-15 * np.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = 1.0 / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                if zeta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(1.0 + t * t)
                s = c * t
                for i in range(length):
                    if along_rows:
                        bp, bq = b[p, i], b[q, i]
                        b[p, i], b[q, i] = c * bp - s * bq, s * bp + c * bq
                    else:
                        bp, bq = b[i, p], b[i, q]
                        b[i, p], b[i, q] = c * bp - s * bq, s * bp + c * bq
                for i in range(vecs.shape[0] if vecs.shape[1] > 0 else 0):
                    vp, vq = vecs[i, p], vecs[i, q]
                    vecs[i, p], vecs[i, q] = c * vp - s * vq, s * vp + c * vq
        if not rotated:
            break
    return tiny


@jit()
def lu_solve(A, b, k):
    """Overwrite ``b[:k]`` with ``A[:k, :k]⁻¹ b[:k]`` (LU with partial pivoting, ``A``
    overwritten); False if a pivot is exactly zero or the answer is not finite."""
    for j in range(k):
        piv, big = j, abs(A[j, j])
        for r in range(j + 1, k):
            if abs(A[r, j]) > big:
                piv, big = r, abs(A[r, j])
        if not big > 0.0:
            return False
        if piv != j:
            for col in range(k):
                A[j, col], A[piv, col] = A[piv, col], A[j, col]
            b[j], b[piv] = b[piv], b[j]
        d = A[j, j]
        for r in range(j + 1, k):
            f = A[r, j] / d
            if f != 0.0:
                for col in range(j + 1, k):
                    A[r, col] -= f * A[j, col]
                b[r] -= f * b[j]
    for j in range(k - 1, -1, -1):
        s = b[j]
        for col in range(j + 1, k):
            s -= A[j, col] * b[col]
        b[j] = s / A[j, j]
        if not np.isfinite(b[j]):
            return False
    return True


@jit()
def _orthogonal_solve(U, V, b, m, c, rel_cut, w, s):
    r"""``s[:c]`` from ``U`` (m, c) and ``V`` (c, c) with ``U = K V``: :func:`jacobi_sweeps`
    makes the columns of ``U`` orthogonal (rotating ``V`` alike), so :math:`K = \sum_j u_j
    \sigma_j v_j^T`, :math:`\sigma_j = \|U_{:j}\|`, and :math:`s = \sum_{\sigma_j > cut} v_j
    (U_{:j}^T b)/\sigma_j^2`, ``cut = rel_cut`` :math:`\sigma_{max}`; ``w`` (≥c,) scratch."""
    jacobi_sweeps(U[:m, :c], V[:c, :c], False)
    smax = 0.0
    for j in range(c):
        ss = 0.0
        for t in range(m):
            ss += U[t, j] * U[t, j]
        w[j] = ss  # σ_j²
        smax = max(smax, np.sqrt(ss))
    cut = rel_cut * smax
    for j in range(c):
        if np.sqrt(w[j]) > cut:
            d = 0.0
            for t in range(m):
                d += U[t, j] * b[t]
            w[j] = d / w[j]
        else:
            w[j] = 0.0
    for i in range(c):
        acc = 0.0
        for j in range(c):
            acc += V[i, j] * w[j]
        s[i] = acc


@jit()
def lstsq_columns(A, b, cols, U, V, w, s):
    r"""``s[:c]``: the minimum-norm least-squares solution of ``A[:, cols[:c]] s = b``, ``c =
    len(cols)``, by :func:`_orthogonal_solve` on the chosen columns of ``A`` (m, ·) copied into
    ``U`` (m, ≥c), ``V`` (≥c, ≥c) from ``I``; ``w`` (≥c,) scratch. Singular values at or below
    :math:`10 \max(m, c)\,\varepsilon\,\sigma_{max}` are cut: the sweeps leave the columns
    beyond the rank (all but ``m`` of a wide system, a repeated one) at rounding level, up to
    about :math:`\max(m, c)\,\varepsilon\,\sigma_{max}` (1.06× that at most on 3,000 random
    systems), and a cut at :math:`\varepsilon\sigma_{max}` would divide by them. No LAPACK
    call: numba's ``lstsq`` costs a few µs on these 1–14-column systems.
    """
    m, c = A.shape[0], cols.shape[0]
    for i in range(m):
        for j in range(c):
            U[i, j] = A[i, cols[j]]
    for i in range(c):
        for j in range(c):
            V[i, j] = 1.0 if i == j else 0.0
    _orthogonal_solve(U, V, b, m, c, 10.0 * max(m, c) * _EPS, w, s)


@jit()
def lstsq_min_norm(K, r, k, U, V, w, s):
    r"""``s[:k]``: the minimum-norm least-squares solution of ``K[:k, :k] s = r[:k]``
    (``numpy.linalg.lstsq``'s default cut, :math:`k\varepsilon\sigma_{max}`), by
    :func:`_orthogonal_solve` on ``U = K`` with ``V = I``. ``U``, ``V`` (≥k, ≥k) and ``w`` (≥k,)
    are scratch.
    """
    for i in range(k):
        for j in range(k):
            U[i, j] = K[i, j]
            V[i, j] = 1.0 if i == j else 0.0
    _orthogonal_solve(U, V, r, k, k, k * _EPS, w, s)
