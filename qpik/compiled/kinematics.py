r"""Robot kinematics on packed arrays: the layouts, :func:`robot_kinematics`,
:func:`chain_kinematics` and :class:`CompiledKinematics`.

The kernels of :mod:`qpik._kernels` take fourteen arrays; here a robot is one parameter vector
and the results one buffer (:func:`unpack_buffer`), compiled with numba or run as plain Python
(:data:`HAVE_NUMBA`). Two kinds of robot share the buffer:

* :data:`KIND_DH`, a DH chain (:meth:`DHArrays.packed`, :func:`unpack_params`): the forward pass
  of :func:`qpik._kernels.fk_jac_grad`;
* :data:`KIND_TREE`, a serial chain of a kinematic tree (a URDF chain,
  :meth:`TreeArrays.packed`, :func:`unpack_tree`): the forward pass of
  :func:`qpik._tree.pose_jacobian`, whose world Jacobian ``[J_v; J_ω]`` is split into
  the buffer's ``J = J_v`` and ``axes = J_ωᵀ``.

In both, ``axes`` holds the angular Jacobian columns :math:`J_{\omega,j}` (the joint axis
:math:`z_j` of a revolute joint, 0 for a prismatic one), so the positional Hessian of either is
:math:`H_{ij} = J_{\omega,\min(i,j)} \times J_{v,\max(i,j)}` and one
:func:`qpik._kernels.manipulability_gradient` gives ``w`` and ``∇w`` of both.

:func:`tip_kinematics_packed` runs either kind's forward pass into a tip buffer
(:func:`unpack_tip`: the tip pose, the world Jacobian ``[J_v; J_ω]``, ``∇w``) for the robots'
Python methods (:mod:`qpik.robots.tip`), reading ``params`` only.
"""

from __future__ import annotations

import functools
import sys
import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np

from .. import _kernels, _tree
from .._kernels import HAVE_NUMBA, _jit, fk_jac_grad, manipulability_gradient
from .._tree import pose_jacobian
from .jit import plain_namespace

KIND_DH = 0
"""The kinematics kind of a DH chain (:func:`unpack_params`)."""
KIND_TREE = 1
"""The kinematics kind of a serial chain of a kinematic tree (:func:`unpack_tree`)."""


# Packed form: one parameter vector and one buffer instead of fourteen arrays, because numba's
# dispatch costs ~0.1 µs per argument, more than the forward pass of a 5-DOF arm.
@_jit()
def unpack_params(params, n):
    """Views ``(d, a, cos_alpha, sin_alpha, offset, modified, base, tool)`` of ``params``.

    Layout (length ``5 n + 33``): ``d | a | cos α | sin α | offset`` (n each), ``base`` and
    ``tool`` (16 each, row-major), ``modified`` (1.0 or 0.0).
    """
    base = params[5 * n : 5 * n + 16].reshape((4, 4))
    tool = params[5 * n + 16 : 5 * n + 32].reshape((4, 4))
    return (
        params[0:n],
        params[n : 2 * n],
        params[2 * n : 3 * n],
        params[3 * n : 4 * n],
        params[4 * n : 5 * n],
        params[5 * n + 32] != 0.0,
        base,
        tool,
    )


@_jit()
def unpack_buffer(buf, n):
    """Views ``(x, J, grad, axes, points, basis)`` of ``buf`` (length :data:`buffer_size`
    ``12 + 13 n``; its last 9 entries are the tool's orientation, :func:`unpack_rotation`)."""
    return (
        buf[0:3],
        buf[3 : 3 + 3 * n].reshape((3, n)),
        buf[3 + 3 * n : 3 + 4 * n],
        buf[3 + 4 * n : 3 + 7 * n].reshape((n, 3)),
        buf[3 + 7 * n : 3 + 10 * n].reshape((n, 3)),
        buf[3 + 10 * n : 3 + 13 * n].reshape((3, n)),
    )


@_jit()
def unpack_rotation(buf, n):
    """The tool's world orientation ``R`` (3, 3) in ``buf`` (:func:`unpack_buffer`)."""
    return buf[3 + 13 * n : 12 + 13 * n].reshape((3, 3))


@_jit()
def dh_params_size(n):
    """Length of a DH chain's parameter vector (:func:`unpack_params`): ``5 n + 33``."""
    return 5 * n + 33


@_jit()
def tree_params_size(n):
    """Length of a tree chain's parameter vector (:func:`unpack_tree`): ``26 n + 32``."""
    return 16 * (n + 1) + 4 * n + 6 * n + 16


@_jit()
def unpack_tree(params, n):
    """Views ``(fixed, axis, prismatic, J6, T)`` of a tree chain's ``params``.

    Layout (length :func:`tree_params_size`): the fixed transforms ``M_0 .. M_n``
    (n + 1, 4, 4) row-major, the unit joint axes (n, 3), ``prismatic`` (n,) as 1.0 or 0.0
    (:meth:`TreeArrays.packed`); then the forward pass's own buffers, the world Jacobian
    ``J6`` (6, n) and the tip pose ``T`` (4, 4), written by every call of :func:`tree_kinematics`.
    """
    o = 16 * (n + 1)
    fixed = params[0:o].reshape((n + 1, 4, 4))
    axis = params[o : o + 3 * n].reshape((n, 3))
    o += 3 * n
    prismatic = params[o : o + n]
    o += n
    J6 = params[o : o + 6 * n].reshape((6, n))
    o += 6 * n
    return fixed, axis, prismatic, J6, params[o : o + 16].reshape((4, 4))


@_jit()
def tree_pass(q, fixed, axis, prismatic, T, J6, J_out, grad_out, axes, points, basis):
    """The tree chain's forward pass: :func:`qpik._tree.pose_jacobian` into the tip pose
    ``T`` (4, 4) and the world Jacobian ``J6`` (6, n), its rows split into ``J_out = J_v``
    (3, n) and ``axes = J_ωᵀ`` (n, 3), then :func:`qpik._kernels.manipulability_gradient` into
    ``grad_out = ∇w`` (n,); returns ``w``. ``points`` (n, 3) and ``basis`` (3, n) are
    workspaces (the joint origins [m] after the call). Unchecked.
    """
    n = q.shape[0]
    pose_jacobian(q, fixed, axis, prismatic, T, J6, points)
    for j in range(n):
        for r in range(3):
            J_out[r, j] = J6[r, j]
            axes[j, r] = J6[3 + r, j]
    return manipulability_gradient(J_out, axes, basis, grad_out)


@_jit()
def tree_fk_jac_grad(q, params, x_out, J_out, grad_out, axes, points, basis, R_out):
    """The outputs of :func:`fk_jac_grad` for a tree chain: ``x_out`` (3,) [m],
    ``J_out = J_v`` (3, n), ``axes = J_ωᵀ`` (n, 3), ``grad_out = ∇w`` (n,), ``R_out`` (3, 3);
    returns ``w``.

    :func:`tree_pass` on the model of ``params`` (:func:`unpack_tree`), with the pose and the
    world Jacobian in the forward pass's buffers at the end of ``params``.
    Unchecked (:func:`tree_kinematics` checks).
    """
    n = q.shape[0]
    fixed, axis, prismatic, J6, T = unpack_tree(params, n)
    w = tree_pass(q, fixed, axis, prismatic, T, J6, J_out, grad_out, axes, points, basis)
    for r in range(3):
        x_out[r] = T[r, 3]
        for c in range(3):
            R_out[r, c] = T[r, c]
    return w


@_jit()
def tree_kinematics(q, params, buf):
    """:func:`tree_fk_jac_grad` on the packed layouts of :func:`unpack_tree` and
    :func:`unpack_buffer`; returns ``w``, or ``nan`` (buffer untouched) if ``q`` has a
    non-finite entry or the lengths do not match ``n = len(q)``. Writes the forward pass's
    buffers at the end of ``params``: one ``params`` per thread."""
    n = q.shape[0]
    if params.shape[0] != tree_params_size(n) or buf.shape[0] != buffer_size(n):
        return np.nan
    for i in range(n):
        if not np.isfinite(q[i]):
            return np.nan
    x, J, grad, axes, points, basis = unpack_buffer(buf, n)
    R = unpack_rotation(buf, n)
    return tree_fk_jac_grad(q, params, x, J, grad, axes, points, basis, R)


@_jit(inline=True)
def robot_kinematics(q, params, kind, x_out, J_out, grad_out, axes, points, basis, R_out):
    """:func:`fk_jac_grad` of a DH chain (``kind`` :data:`KIND_DH`) or
    :func:`tree_fk_jac_grad` (:data:`KIND_TREE`) into the views of :func:`unpack_buffer` and
    :func:`unpack_rotation`; returns ``w``. ``params`` may be longer than the kind's layout (the
    hot path's slot fits either); the inputs are not checked (the hot path has).
    """
    if kind == KIND_TREE:
        return tree_fk_jac_grad(q, params, x_out, J_out, grad_out, axes, points, basis, R_out)
    d, a, ca, sa, offset, modified, base, tool = unpack_params(params, q.shape[0])
    return fk_jac_grad(
        q, d, a, ca, sa, offset, modified, base, tool, x_out, J_out, grad_out, axes, points,
        basis, R_out,
    )  # fmt: skip


@_jit()
def buffer_size(n):
    """Length of the kinematics buffer of :func:`unpack_buffer`: ``12 + 13 n``."""
    return 12 + 13 * n


@_jit()
def fk_jac_grad_packed(q, params, buf):
    """:func:`fk_jac_grad` on the packed layouts of :func:`unpack_params` and
    :func:`unpack_buffer`; ``nan`` also if their lengths do not match ``n = len(q)``.
    """
    n = q.shape[0]
    if params.shape[0] != dh_params_size(n) or buf.shape[0] != buffer_size(n):
        return np.nan
    d, a, ca, sa, offset, modified, base, tool = unpack_params(params, n)
    x, J, grad, axes, points, basis = unpack_buffer(buf, n)
    R = unpack_rotation(buf, n)
    return fk_jac_grad(
        q, d, a, ca, sa, offset, modified, base, tool, x, J, grad, axes, points, basis, R
    )


@_jit()
def tip_size(n):
    """Length of the tip buffer of :func:`tip_kinematics_packed`: ``28 + 20 n``."""
    return 16 + 7 * n + buffer_size(n)


@_jit()
def unpack_tip(out, n):
    """Views ``(T, J6, grad)`` of a tip buffer (:func:`tip_size`): the tip pose (4, 4), the
    world Jacobian ``[J_v; J_ω]`` (6, n) and ``∇w`` (n,); the kinematics buffer of
    :func:`unpack_buffer` follows them (a workspace)."""
    return (
        out[0:16].reshape((4, 4)),
        out[16 : 16 + 6 * n].reshape((6, n)),
        out[16 + 6 * n : 16 + 7 * n],
    )


@_jit()
def tip_kinematics_packed(q, params, kind, out):
    """The tip pose, the world Jacobian and ``∇w`` of a DH chain (``kind`` :data:`KIND_DH`,
    :func:`fk_jac_grad`) or a tree chain (:data:`KIND_TREE`, :func:`tree_pass`) in one forward
    pass, into ``out`` (:func:`unpack_tip`); returns ``w``.

    ``nan`` (``out`` partly written) if ``q`` has a non-finite entry or a length that does not
    match ``params`` and ``out``. ``params`` is only read, so one chain's ``params`` may serve
    any number of threads, each with its own ``out``.
    """
    n = q.shape[0]
    size = tree_params_size(n) if kind == KIND_TREE else dh_params_size(n)
    if params.shape[0] != size or out.shape[0] != tip_size(n):
        return np.nan
    for i in range(n):
        if not np.isfinite(q[i]):
            return np.nan
    T, J6, grad = unpack_tip(out, n)
    ws = out[16 + 7 * n :]
    x, J, _, axes, points, basis = unpack_buffer(ws, n)
    if kind == KIND_TREE:
        fixed, axis, prismatic, _, _ = unpack_tree(params, n)
        return tree_pass(q, fixed, axis, prismatic, T, J6, J, grad, axes, points, basis)
    d, a, ca, sa, offset, modified, base, tool = unpack_params(params, n)
    R = unpack_rotation(ws, n)
    w = fk_jac_grad(
        q, d, a, ca, sa, offset, modified, base, tool, x, J, grad, axes, points, basis, R
    )
    for r in range(3):
        for c in range(3):
            T[r, c] = R[r, c]
        T[r, 3] = x[r]
        T[3, r] = 0.0
        for j in range(n):
            J6[r, j] = J[r, j]
            J6[3 + r, j] = axes[j, r]
    T[3, 3] = 1.0
    return w


@functools.cache
def plain_kernels() -> SimpleNamespace:
    """Every kernel of this module, of :mod:`qpik._kernels` and of :mod:`qpik._tree` as
    plain Python, all the way down (:func:`qpik.compiled.jit.plain_namespace`)."""
    return plain_namespace([_tree, _kernels, sys.modules[__name__]])


# --------------------------------------------------------------------------- python side
_F64 = np.dtype(np.float64)


@dataclass(frozen=True)
class DHArrays:
    """A DH chain as the flat float64 arrays the kernels take.

    ``d, a`` (n,) [m]; ``cos_alpha, sin_alpha`` (n,) of the twists; ``offset`` (n,) [rad];
    ``modified`` the convention flag; ``base, tool`` (4, 4).
    """

    d: np.ndarray
    a: np.ndarray
    cos_alpha: np.ndarray
    sin_alpha: np.ndarray
    offset: np.ndarray
    modified: bool
    base: np.ndarray
    tool: np.ndarray

    kind: ClassVar[int] = KIND_DH

    @classmethod
    def from_chain(cls, chain: Any) -> DHArrays:  # a DHChain (which imports this module)
        """The arrays of ``chain`` (copies: later changes to the chain do not leak in)."""
        d, a, alpha, offset = np.array([[r.d, r.a, r.alpha, r.offset] for r in chain.rows]).T
        return cls(
            np.ascontiguousarray(d),
            np.ascontiguousarray(a),
            np.cos(alpha),
            np.sin(alpha),
            np.ascontiguousarray(offset),
            chain.convention == "modified",
            np.array(chain.base, dtype=float),
            np.array(chain.tool, dtype=float),
        )

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.d.shape[0]

    @property
    def args(self) -> tuple:
        """``(d, a, cos_alpha, sin_alpha, offset, modified, base, tool)``: the kernels' chain
        arguments, in order.
        """
        return (
            self.d,
            self.a,
            self.cos_alpha,
            self.sin_alpha,
            self.offset,
            self.modified,
            self.base,
            self.tool,
        )

    def packed(self) -> np.ndarray:
        """The parameter vector of :func:`unpack_params` (:func:`dh_params_size`,)."""
        flag = np.array([1.0 if self.modified else 0.0])
        parts = (self.d, self.a, self.cos_alpha, self.sin_alpha, self.offset)
        return np.concatenate([*parts, self.base.ravel(), self.tool.ravel(), flag])


@dataclass(frozen=True)
class TreeArrays:
    """A serial chain of a kinematic tree as the flat float64 arrays the kernels take.

    ``fixed`` (n + 1, 4, 4) the fixed transforms ``M_0 .. M_n`` [m]; ``axis`` (n, 3) the unit
    joint axes in their joint frames; ``prismatic`` (n,) bools (model of
    :mod:`qpik._tree`).
    """

    fixed: np.ndarray
    axis: np.ndarray
    prismatic: np.ndarray

    kind: ClassVar[int] = KIND_TREE

    @classmethod
    def from_chain(cls, chain: Any) -> TreeArrays:  # a TreeChain
        """The arrays of ``chain`` (its properties return copies)."""
        return cls(chain.fixed, chain.axis, chain.prismatic)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.prismatic.shape[0]

    def packed(self) -> np.ndarray:
        """The parameter vector of :func:`unpack_tree` (:func:`tree_params_size`,): the model,
        then zeros for the forward pass's buffers."""
        scratch = np.zeros(6 * self.n + 16)
        parts = (self.fixed.ravel(), self.axis.ravel(), self.prismatic.astype(float), scratch)
        return np.concatenate(parts)


@dataclass(frozen=True)
class ChainKinematics:
    """The kinematics of a DH chain at one ``q`` (:func:`chain_kinematics`; its own arrays).

    ``x`` (3,) [m], ``J`` (3, n) [m/rad], ``w`` [m³], ``grad`` (n,) [m³/rad], joint axes
    ``axes`` (n, 3) and points on them ``points`` (n, 3) [m], tool orientation ``R`` (3, 3).
    """

    x: np.ndarray
    J: np.ndarray
    w: float
    grad: np.ndarray
    axes: np.ndarray
    points: np.ndarray
    R: np.ndarray

    def transform(self) -> np.ndarray:
        """The tool pose ``T`` (4, 4): ``[[R, x], [0, 0, 0, 1]]``."""
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = self.x
        return T


def chain_kinematics(params: np.ndarray, q: np.ndarray) -> ChainKinematics:
    """``x, J, w, ∇w``, the joint axes and the tool pose of a chain at ``q`` (n,) [rad], from
    the kernels (compiled with numba, else plain Python): what :class:`~qpik.robots.DHChain`
    computes, written once. ``params`` is :meth:`DHArrays.packed`; fresh arrays every call
    (thread-safe).

    Raises
    ------
    InvalidInputError
        If ``q`` does not have the chain's length or is not finite.
    """
    q = np.ascontiguousarray(q, dtype=float)
    n = q.shape[0]
    buf = np.empty(buffer_size.py_func(n))
    kernel = fk_jac_grad_packed if HAVE_NUMBA else plain_kernels().fk_jac_grad_packed
    w = kernel(q, params, buf)
    if w != w:
        from ..errors import InvalidInputError

        raise InvalidInputError(
            f"q must be a finite vector of {(params.shape[0] - 33) // 5}, got {q}"
        )
    x, J, grad, axes, points, _ = unpack_buffer.py_func(buf, n)
    return ChainKinematics(x, J, float(w), grad, axes, points, unpack_rotation.py_func(buf, n))


class CompiledKinematics:
    """``(x, J, w, ∇w)`` of a :class:`~qpik.robots.DHChain` from the compiled kernels.

    Holds the chain's packed arrays and one buffer, so :meth:`update` allocates nothing. The
    arrays it returns are views into that buffer, overwritten by the next call: copy what you
    keep (and use one instance per thread). Without numba (``HAVE_NUMBA`` false) the same
    kernels run as plain Python.

    Parameters
    ----------
    chain : DHChain
        Read once, at construction.

    Attributes
    ----------
    x (3,) [m], J (3, n) [m/rad], grad (n,) [m³/rad] : results of the last :meth:`update`
    axes (n, 3), points (n, 3) [m] : joint axes and points on them, world frame

    Examples
    --------
    >>> from qpik.robots import paper_arm
    >>> kin = CompiledKinematics(paper_arm())
    >>> x, J, w, grad = kin.update(np.full(5, 0.5))
    """

    def __init__(self, chain: Any) -> None:  # a DHChain
        self.chain = chain
        self.dh = DHArrays.from_chain(chain)
        self.n = n = chain.n
        self._shape = (n,)
        self._params = self.dh.packed()
        self._buf = np.zeros(buffer_size.py_func(n))
        self.x, self.J, self.grad, self.axes, self.points, _ = unpack_buffer.py_func(self._buf, n)
        self.R = unpack_rotation.py_func(self._buf, n)

    def update(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """Kinematics at ``q`` (n,) [rad]: ``x`` (3,) [m], ``J`` (3, n) [m/rad], ``w`` [m³] and
        ``∇w`` (n,) [m³/rad] (views into this object's buffer).

        Raises
        ------
        InvalidInputError
            If ``q`` does not have shape ``(n,)`` or is not finite.
        """
        if q.__class__ is not np.ndarray or q.dtype is not _F64 or q.strides != (8,):
            q = np.ascontiguousarray(self.chain.check_q(q))
        w = fk_jac_grad_packed(q, self._params, self._buf)
        if w != w:  # nan: q has the wrong length or a non-finite entry
            self.chain.check_q(q)  # raises, naming the value
        return self.x, self.J, w, self.grad

    def dls(self, u: np.ndarray, damping: float, z: np.ndarray, out: np.ndarray) -> np.ndarray:
        """:func:`qpik._kernels.dls_kernel` into ``out`` (n,) at the Jacobian of the last
        :meth:`update`.

        ``u`` (3,) [m/s], ``damping`` λ [m], ``z`` (n,) [rad/s]; unchecked (hot path).
        """
        _kernels.dls_kernel(self.J, u, damping, z, out)
        return out

    def warmup(self) -> float:
        """Compile (or load from numba's cache) the kernels used here; return the seconds taken.

        The buffers hold the kinematics at ``q = 0`` afterwards.
        """
        start = time.perf_counter()
        self.update(np.zeros(self.n))
        self.dls(np.zeros(3), 1.0, np.zeros(self.n), np.empty(self.n))
        return time.perf_counter() - start
