"""The bodies' world frames of a URDF tree chain in one kernel (compiled with numba, else plain
Python): :func:`tree_frames_kernel`, the formulas of :func:`qpik.robots.frames.tree_frames`."""

from __future__ import annotations

import numpy as np

from .jit import jit


@jit()
def tree_frames_kernel(q, fixed, axis, prismatic, poses, axes, points):
    """Fill ``poses`` (n + 1, 4, 4), ``axes`` (n, 3), ``points`` (n, 3) at ``q`` (n,) for the
    chain ``M_0 X_1(q_1) M_1 ⋯`` (:mod:`qpik.compiled.tree_kernels`): body ``i + 1`` is
    ``poses[i] · M_i · X_i(q_i)``."""
    n = q.shape[0]
    for r in range(4):
        for c in range(4):
            poses[0, r, c] = 1.0 if r == c else 0.0
    joint = np.empty((4, 4))
    x = np.empty((4, 4))
    for i in range(n):
        for r in range(4):
            for c in range(4):
                acc = 0.0
                for k in range(4):
                    acc += poses[i, r, k] * fixed[i, k, c]
                joint[r, c] = acc
        a0, a1, a2 = axis[i, 0], axis[i, 1], axis[i, 2]
        for r in range(3):
            axes[i, r] = joint[r, 0] * a0 + joint[r, 1] * a1 + joint[r, 2] * a2
            points[i, r] = joint[r, 3]
        for r in range(4):
            for c in range(4):
                x[r, c] = 1.0 if r == c else 0.0
        if prismatic[i]:
            x[0, 3], x[1, 3], x[2, 3] = q[i] * a0, q[i] * a1, q[i] * a2
        else:  # Rodrigues: I + s K + (1 − c) K²
            ct, st = np.cos(q[i]), np.sin(q[i])
            v = 1.0 - ct
            x[0, 0], x[0, 1], x[0, 2] = (
                ct + a0 * a0 * v,
                a0 * a1 * v - a2 * st,
                a0 * a2 * v + a1 * st,
            )
            x[1, 0], x[1, 1], x[1, 2] = (
                a1 * a0 * v + a2 * st,
                ct + a1 * a1 * v,
                a1 * a2 * v - a0 * st,
            )
            x[2, 0], x[2, 1], x[2, 2] = (
                a2 * a0 * v - a1 * st,
                a2 * a1 * v + a0 * st,
                ct + a2 * a2 * v,
            )
        for r in range(4):
            for c in range(4):
                acc = 0.0
                for k in range(4):
                    acc += joint[r, k] * x[k, c]
                poses[i + 1, r, c] = acc
