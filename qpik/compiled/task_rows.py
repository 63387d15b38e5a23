"""The task kinds of the compiled step and the weight root applied to a task's rows, in a
module without entry kernels (the tasks and :func:`qpik.qp.stack_level` import it;
:mod:`qpik.compiled.tasks_kernels` runs the step)."""

from __future__ import annotations

import numpy as np

from .jit import jit

# task kinds
KIND_POSITION, KIND_ORIENTATION, KIND_POSE = 1, 2, 3
KIND_POSTURE, KIND_DAMPING, KIND_MANIPULABILITY = 4, 5, 6


@jit()
def weighted_rows_kernel(Jt, ut, st, m, n, c, full, A, b, u_s, r0, scalable):
    """Rows ``r0..r0+m`` of ``A, b`` (and ``u_s`` when ``scalable``): ``W^{1/2}`` (``c``,
    diagonal or row-major (m, m)) times ``Jt[:m], ut[:m], st[:m]``, as
    :func:`qpik.qp.stack_level` forms them."""
    if full == 0:
        for i in range(m):
            s = c[i]
            for j in range(n):
                A[r0 + i, j] = s * Jt[i, j]
            b[r0 + i] = s * ut[i]
            if scalable:
                u_s[r0 + i] = s * st[i]
        return
    for i in range(m):
        for j in range(n):
            acc = 0.0
            for k in range(m):
                acc += c[i * m + k] * Jt[k, j]
            A[r0 + i, j] = acc
        acc = 0.0
        acc_s = 0.0
        for k in range(m):
            acc += c[i * m + k] * ut[k]
            acc_s += c[i * m + k] * st[k]
        b[r0 + i] = acc
        if scalable:
            u_s[r0 + i] = acc_s


def root_times(root: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``W^{1/2} x`` for a full root ``root`` (m, m) and ``x`` (m,) or (m, n), summed in the
    order :func:`weighted_rows_kernel` sums (the general path's stacking,
    :func:`qpik.qp.stack_level`, uses it so that both paths' rows agree to the last bit)."""
    m = root.shape[0]
    mat = np.array(x, dtype=float, order="C").reshape(m, -1)
    n = mat.shape[1]
    c = np.array(root, dtype=float, order="C").reshape(-1)
    A, b, zeros = np.empty((m, n)), np.empty(m), np.zeros(m)
    weighted_rows_kernel(mat, zeros, zeros, m, n, c, 1, A, b, zeros, 0, False)
    return A.reshape(x.shape)
