r"""One iteration of the limit-aware DLS IK, compiled (:func:`~qpik.motion.line.limit_aware_ik`).

:func:`clamped_dls_step` is the iteration's update with joint clamping: with the free joints
``F`` (all at first), ``Δq_F = z_F + J_Fᵀ (J_F J_Fᵀ + λ² I)⁻¹ (e − J_C Δq_C − J_F z_F)``
(the DLS step of the free joints, ``C`` the clamped ones); a free joint whose update leaves
``[lo, hi]`` is set onto the face, moves to ``C``, and the free joints are solved again, until
none leaves the box. The ``m × m`` system is solved by LU with partial pivoting
(:func:`~qpik.compiled.linalg.lu_solve`). It is the same update as the plain-Python loop of
:func:`~qpik.motion.line.limit_aware_ik`, to rounding (``tests/test_planning.py`` compares
them); ``False`` (a zero pivot, a non-finite answer) sends the caller to that loop.
"""

from __future__ import annotations

import numpy as np

from ..compiled.jit import jit
from ..compiled.linalg import lu_solve


@jit()
def clamped_dls_step(q, jac, e, z, lo, hi, damping, dq):
    """Write the clamped update into ``dq`` (n,) (module doc); False when a solve failed."""
    m, n = jac.shape
    free = np.ones(n, dtype=np.bool_)
    dq[:] = 0.0
    lam2 = damping * damping
    A = np.empty((m, m))
    r = np.empty(m)
    while True:
        count = 0
        for j in range(n):
            if free[j]:
                count += 1
        if count == 0:
            return True
        for a in range(m):
            s = e[a]
            for j in range(n):
                s -= jac[a, j] * (z[j] if free[j] else dq[j])
            r[a] = s
            for b in range(m):
                t = lam2 if a == b else 0.0
                for j in range(n):
                    if free[j]:
                        t += jac[a, j] * jac[b, j]
                A[a, b] = t
        if not lu_solve(A, r, m):
            return False
        out = False
        trial = np.empty(n)
        for j in range(n):
            if free[j]:
                s = z[j]
                for a in range(m):
                    s += jac[a, j] * r[a]
                trial[j] = s
                if not np.isfinite(s):
                    return False
                if q[j] + s < lo[j] or q[j] + s > hi[j]:
                    out = True
        if not out:
            for j in range(n):
                if free[j]:
                    dq[j] = trial[j]
            return True
        for j in range(n):
            if free[j] and (q[j] + trial[j] < lo[j] or q[j] + trial[j] > hi[j]):
                dq[j] = min(max(q[j] + trial[j], lo[j]), hi[j]) - q[j]
                free[j] = False
