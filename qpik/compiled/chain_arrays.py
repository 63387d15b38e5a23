r"""The Python side of the kinematics kernels: a chain's packed arrays and the compiled pass.

:class:`DHArrays` and :class:`TreeArrays` hold a DH chain or a URDF tree chain as the flat
float64 arrays the kernels of :mod:`qpik.compiled.kinematics` take (:meth:`DHArrays.packed`,
:meth:`TreeArrays.packed`); :func:`chain_kinematics` is one forward pass of a DH chain
(``x``, ``J``, ``w``, ``∇w``, the axes, the tool rotation) as new arrays, what
:class:`~qpik.robots.DHChain` calls; :class:`CompiledKinematics` keeps the buffers for a loop.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from . import dh_kernels
from .dh_kernels import HAVE_NUMBA
from .kinematics import (
    KIND_DH,
    KIND_TREE,
    buffer_size,
    fk_jac_grad_packed,
    plain_kernels,
    unpack_buffer,
    unpack_rotation,
)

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
    :mod:`qpik.compiled.tree_kernels`).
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
        """:func:`qpik.compiled.dh_kernels.dls_kernel` into ``out`` (n,) at the Jacobian of the last
        :meth:`update`.

        ``u`` (3,) [m/s], ``damping`` λ [m], ``z`` (n,) [rad/s]; unchecked (hot path).
        """
        dh_kernels.dls_kernel(self.J, u, damping, z, out)
        return out

    def warmup(self) -> float:
        """Compile (or load from numba's cache) the kernels used here; return the seconds taken.

        The buffers hold the kinematics at ``q = 0`` afterwards.
        """
        start = time.perf_counter()
        self.update(np.zeros(self.n))
        self.dls(np.zeros(3), 1.0, np.zeros(self.n), np.empty(self.n))
        return time.perf_counter() - start
