r"""Kinematics of a serial chain of a kinematic tree (URDF), one source run compiled or plain.

With numba installed (the ``qpik[fast]`` extra) the kernels are ``@njit(cache=True)``; without it
they are the same functions run as plain Python. :func:`plain_kernels` rebuilds every kernel over
a namespace in which the kernels it calls are plain too, so both ways run the same source.

Model
-----
A chain of ``n`` moving joints with fixed transforms :math:`M_0, \dots, M_n` between them,

.. math::

    T(q) = M_0\, X_1(q_1)\, M_1\, X_2(q_2) \cdots X_n(q_n)\, M_n ,

where :math:`X_i` is a rotation by :math:`q_i` [rad] about the unit axis :math:`a_i` (revolute or
continuous joint) or a translation by :math:`q_i` [m] along it (prismatic), both through the
origin of the joint frame, as in a URDF ``<joint>``: :math:`M_{i-1}` is the joint's ``<origin>``
times every fixed joint folded in before it, and :math:`M_n` the fixed joints up to the tip.

Forward pass
------------
The frame is kept as its world axes ``c0, c1, c2`` and origin ``p`` (3-tuples). A fixed
transform :math:`M = (R, t)` gives :math:`c_k \leftarrow \sum_l c_l R_{lk}`,
:math:`p \leftarrow p + \sum_l c_l t_l`. The world axis of joint ``i`` is
:math:`z_i = \sum_l c_l a_{il}`. Since :math:`R\,\mathrm{Rot}(a, \theta) = \mathrm{Rot}(Ra,
\theta)\,R`, a revolute joint turns each axis about :math:`z_i` (Rodrigues)

.. math::

    c_k \leftarrow c_k \cos\theta + (z_i \times c_k) \sin\theta
    + z_i\,(z_i \cdot c_k)(1 - \cos\theta),

and a prismatic joint moves the origin, :math:`p \leftarrow p + q_i z_i`.

Jacobian and Hessian
--------------------
The world-frame Jacobian at the tip origin :math:`p_e` (linear rows first, then angular:
pinocchio's ``LOCAL_WORLD_ALIGNED``) has the columns

.. math::

    \begin{bmatrix} J_{v,j} \\ J_{\omega,j} \end{bmatrix} =
    \begin{bmatrix} z_j \times (p_e - p_j) \\ z_j \end{bmatrix} \text{ (revolute)}, \qquad
    \begin{bmatrix} z_j \\ 0 \end{bmatrix} \text{ (prismatic)},

with :math:`p_j` the origin of joint ``j``. The positional Hessian
:math:`H_{ij} = \partial J_{v,j} / \partial q_i` (shape ``(n, 3, n)``, ``H[i] = ∂J_v/∂q_i``, as
:meth:`qpik.robots.DHChain.hessian`) is

.. math::

    H_{ij} = J_{\omega,\min(i,j)} \times J_{v,\max(i,j)} :

joint :math:`a = \min(i, j)` moves everything after it rigidly, turning :math:`J_{v,b}` about
:math:`z_a` if it is revolute and leaving it unchanged if it is prismatic
(:math:`J_{\omega,a} = 0`); joint :math:`b = \max(i, j)` moves only the tip, by
:math:`J_{v,b}`, which changes :math:`J_{v,a}` by :math:`z_a \times J_{v,b}` (revolute ``a``) or
not at all (prismatic ``a``). For a revolute chain this is
:math:`z_{\min(i,j)} \times J_{\max(i,j)}`, the DH chains' formula.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from types import FunctionType, ModuleType, SimpleNamespace
from typing import Any

import numpy as np

from .dh_kernels import cross3, dot3  # the 3-vector products, shared with the DH kernels

numba: ModuleType | None  # None without the optional extra qpik[fast]
try:
    import numba
except ImportError:
    numba = None

HAVE_NUMBA: bool = numba is not None
"""Whether the kernels are compiled (numba importable) or run as plain Python."""

#: a compiled kernel (a numba dispatcher) or its plain fallback; both have ``.py_func``
Kernel = Any


def _plain(fn: Kernel) -> Kernel:
    """Fallback for ``njit``: the function itself, with ``.py_func`` like a numba dispatcher."""
    fn.py_func = fn
    return fn


def _jit() -> Callable[[Callable[..., Any]], Kernel]:
    if numba is None:
        return _plain
    return numba.njit(cache=True, error_model="numpy")


@functools.cache
def plain_kernels() -> SimpleNamespace:
    """Every kernel of this module as plain Python, all the way down (no numba dispatch)."""
    namespace = dict(globals())
    kernels = {k: v.py_func for k, v in namespace.items() if hasattr(v, "py_func")}
    for name, fn in kernels.items():
        namespace[name] = FunctionType(fn.__code__, namespace, name, fn.__defaults__)
    return SimpleNamespace(**{name: namespace[name] for name in kernels})


def compiled_kernels() -> SimpleNamespace:
    """Every kernel of this module as numba compiles it (plain Python without numba)."""
    namespace = globals()
    return SimpleNamespace(**{k: v for k, v in namespace.items() if hasattr(v, "py_func")})


# --------------------------------------------------------------------------- 3-vector helpers
@_jit()
def _combine(c0, c1, c2, x, y, z):
    """``x c0 + y c1 + z c2``: the world vector of local coordinates ``(x, y, z)``."""
    return (
        x * c0[0] + y * c1[0] + z * c2[0],
        x * c0[1] + y * c1[1] + z * c2[1],
        x * c0[2] + y * c1[2] + z * c2[2],
    )


@_jit()
def _rotate(c, z, ct, st):
    """``c`` turned about the unit axis ``z`` by the angle of cosine ``ct``, sine ``st``."""
    zc = cross3(z, c)
    k = dot3(z, c) * (1.0 - ct)
    return (
        c[0] * ct + zc[0] * st + z[0] * k,
        c[1] * ct + zc[1] * st + z[1] * k,
        c[2] * ct + zc[2] * st + z[2] * k,
    )


@_jit()
def _apply_fixed(c0, c1, c2, p, m):
    """The frame ``(c0, c1, c2, p)`` times the fixed transform ``m`` (4, 4)."""
    d0 = _combine(c0, c1, c2, m[0, 0], m[1, 0], m[2, 0])
    d1 = _combine(c0, c1, c2, m[0, 1], m[1, 1], m[2, 1])
    d2 = _combine(c0, c1, c2, m[0, 2], m[1, 2], m[2, 2])
    t = _combine(c0, c1, c2, m[0, 3], m[1, 3], m[2, 3])
    return d0, d1, d2, (p[0] + t[0], p[1] + t[1], p[2] + t[2])


# --------------------------------------------------------------------------- kernels
@_jit()
def pose_jacobian(q, fixed, axis, prismatic, T_out, J_out, points):
    """Fill the tip pose ``T_out`` (4, 4) and the world Jacobian ``J_out`` (6, n).

    Parameters
    ----------
    q : (n,) joint positions [rad] or [m] (prismatic)
    fixed : (n + 1, 4, 4) fixed transforms ``M_0 .. M_n``
    axis : (n, 3) unit joint axes, each in its joint frame
    prismatic : (n,) bool (or 1.0 / 0.0), true for a prismatic joint
    T_out, J_out : outputs; ``J_out`` rows ``[J_v; J_ω]`` (module docstring)
    points : (n, 3) workspace, joint origins in the world frame after the call [m]
    """
    n = q.shape[0]
    c0, c1, c2, p = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)
    for i in range(n):
        c0, c1, c2, p = _apply_fixed(c0, c1, c2, p, fixed[i])
        z = _combine(c0, c1, c2, axis[i, 0], axis[i, 1], axis[i, 2])
        for r in range(3):
            points[i, r] = p[r]
            J_out[r, i] = z[r]  # the linear column of a prismatic joint; replaced if revolute
            J_out[3 + r, i] = 0.0 if prismatic[i] else z[r]
        if prismatic[i]:
            p = (p[0] + q[i] * z[0], p[1] + q[i] * z[1], p[2] + q[i] * z[2])
        else:
            ct, st = np.cos(q[i]), np.sin(q[i])
            c0, c1, c2 = _rotate(c0, z, ct, st), _rotate(c1, z, ct, st), _rotate(c2, z, ct, st)
    c0, c1, c2, p = _apply_fixed(c0, c1, c2, p, fixed[n])
    for r in range(3):
        T_out[r, 0], T_out[r, 1], T_out[r, 2], T_out[r, 3] = c0[r], c1[r], c2[r], p[r]
        T_out[3, r] = 0.0
    T_out[3, 3] = 1.0
    for j in range(n):
        if not prismatic[j]:
            z = (J_out[3, j], J_out[4, j], J_out[5, j])
            v = cross3(z, (p[0] - points[j, 0], p[1] - points[j, 1], p[2] - points[j, 2]))
            J_out[0, j], J_out[1, j], J_out[2, j] = v[0], v[1], v[2]


@_jit()
def position_hessian(J, H_out):
    """Fill ``H_out`` (n, 3, n): ``H_out[i][:, j] = J_ω[:, min(i,j)] × J_v[:, max(i,j)]``.

    ``J`` is the (6, n) world Jacobian of :func:`pose_jacobian`; ``H_out[i] = ∂J_v/∂q_i``.
    """
    n = J.shape[1]
    for i in range(n):
        for j in range(n):
            a, b = min(i, j), max(i, j)
            h = cross3((J[3, a], J[4, a], J[5, a]), (J[0, b], J[1, b], J[2, b]))
            H_out[i, 0, j], H_out[i, 1, j], H_out[i, 2, j] = h[0], h[1], h[2]
