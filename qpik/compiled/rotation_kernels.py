r"""Rotation errors of the tasks (compiled with numba, else plain Python): the quaternion of a
rotation matrix, ``rotvec(R* Rᵀ)`` and the pose error ``[p* − p; rotvec(R* Rᵀ)]``.

The formulas of :mod:`qpik.tasks.orientation` and :mod:`qpik.tasks.pose`, kept here so that the
compiled task rows (:mod:`qpik.compiled.tasks_kernels`) and the tasks' own ``compute`` run the
same source.
"""

from __future__ import annotations

import numpy as np

from .jit import jit


@jit()
def quaternion_kernel(m):
    r"""The unit quaternion ``(x, y, z, w)``, ``w ≥ 0`` (the shorter rotation), of the rotation
    matrix ``m`` (its upper-left 3x3 block).

    Shepperd's choice: by the largest of :math:`m_{00}, m_{11}, m_{22}, \mathrm{tr}\,m`, the
    quaternion component it gives best, the others from the sums and differences of ``m``'s
    off-diagonal pairs (scipy's ``Rotation.from_matrix`` of an orthonormal matrix); then
    normalised, and negated if ``w < 0`` (at ``w = 0``: the first non-zero of ``x, y, z``
    made positive).
    """
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    choice, best = 0, m[0, 0]
    if m[1, 1] > best:
        choice, best = 1, m[1, 1]
    if m[2, 2] > best:
        choice, best = 2, m[2, 2]
    if trace > best:
        choice = 3
    if choice == 0:
        x, y, z = 1.0 - trace + 2.0 * m[0, 0], m[1, 0] + m[0, 1], m[2, 0] + m[0, 2]
        w = m[2, 1] - m[1, 2]
    elif choice == 1:
        x, y, z = m[1, 0] + m[0, 1], 1.0 - trace + 2.0 * m[1, 1], m[2, 1] + m[1, 2]
        w = m[0, 2] - m[2, 0]
    elif choice == 2:
        x, y, z = m[2, 0] + m[0, 2], m[2, 1] + m[1, 2], 1.0 - trace + 2.0 * m[2, 2]
        w = m[1, 0] - m[0, 1]
    else:
        x, y, z, w = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], 1.0 + trace
    sign = 1.0 / np.sqrt(x * x + y * y + z * z + w * w)
    if w < 0.0 or (w == 0.0 and (x < 0.0 or (x == 0.0 and (y < 0.0 or (y == 0.0 and z < 0.0))))):
        sign = -sign
    return x * sign, y * sign, z * sign, w * sign


@jit()
def rotation_error_kernel(target, rotation, out, o):
    r"""``out[o:o+3] = rotvec(R* Rᵀ)`` [rad] of ``target = R*`` and ``rotation = R`` (their
    upper-left 3x3 blocks).

    The quaternion of :math:`M = R^* R^T` (:func:`quaternion_kernel`), then
    :math:`\theta = 2\,\mathrm{atan2}(\|v\|, w)` and ``rotvec = θ v / sin(θ/2)`` (the
    series ``2 + θ²/12 + 7θ⁴/2880`` of ``θ / sin(θ/2)`` for ``θ ≤ 1e-3``), as scipy's
    ``as_rotvec``. ``M`` is not re-orthonormalised: both inputs are rotations.
    """
    m = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            m[r, c] = (
                target[r, 0] * rotation[c, 0]
                + target[r, 1] * rotation[c, 1]
                + target[r, 2] * rotation[c, 2]
            )
    x, y, z, w = quaternion_kernel(m)
    angle = 2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), w)
    if angle <= 1e-3:
        a2 = angle * angle
        scale = 2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0
    else:
        scale = angle / np.sin(0.5 * angle)
    out[o] = scale * x
    out[o + 1] = scale * y
    out[o + 2] = scale * z


@jit()
def pose_error_kernel(target, pose, out):
    """``out = [p* − p; rotvec(R* Rᵀ)]`` (6,) [m, rad] of ``pose`` (4, 4) against ``target``
    (4, 4) (:func:`rotation_error_kernel` for the angular part)."""
    for r in range(3):
        out[r] = target[r, 3] - pose[r, 3]
    rotation_error_kernel(target, pose, out, 3)
