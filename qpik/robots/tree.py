r"""A serial chain of revolute, continuous and prismatic joints given by fixed transforms and axes.

:class:`TreeChain` is the robot a URDF chain becomes (:func:`qpik.robots.from_urdf`): the model
:math:`T(q) = M_0 X_1(q_1) M_1 \cdots X_n(q_n) M_n` of :mod:`qpik.compiled.tree_kernels`, whose
kernels compute the pose, the world Jacobian and the positional Hessian, compiled with numba when
it is installed (the ``qpik[fast]`` extra) and as plain Python otherwise. One forward pass gives the
pose, the world Jacobian, the manipulability and its gradient
(:func:`qpik.compiled.kinematics.tip_kinematics_packed`: :func:`qpik.compiled.kinematics.tree_pass`
then :func:`qpik.compiled.dh_kernels.manipulability_gradient`, the DH chains' ``∇w``), and every
method derives from it (:mod:`qpik.robots.tip`). The controllers' compiled hot path
(:mod:`qpik.hotpath`) runs the same forward pass in its state kernel
(:func:`qpik.compiled.kinematics.tree_kinematics`).

Units
-----
``q_i`` is an angle [rad] for a revolute or continuous joint and a length [m] for a prismatic
one; its limits follow (rad, rad/s, ... or m, m/s, ...). The position Jacobian ``J`` has columns
in m/rad (revolute) and m/m (prismatic). The manipulability :math:`w = \sqrt{\det(J J^T)}` is in
m³ for a chain of revolute joints only; with prismatic joints, the columns mix those units, and
``w`` is the volume of the velocity ellipsoid for unit joint speeds in SI units (1 rad/s and
1 m/s counted alike): comparable between configurations of one robot, not between robots.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .._validation import as_real_array, check_vector, short_repr
from ..compiled import tree_kernels
from ..compiled.chain_arrays import TreeArrays
from ..compiled.frames_kernels import tree_frames_kernel
from ..compiled.kinematics import KIND_TREE
from ..errors import InvalidInputError, MissingDependencyError
from .chain import MAX_LENGTH
from .frames import FramesMixin, LinkFrames
from .limits import JointLimits
from .tip import CachedKinematics, TipCache

_RIGID_TOL = 1e-9  # tolerance of the orthonormality check of a fixed rotation [-]


def _check_fixed(fixed: object, n: int) -> np.ndarray:
    """``M_0 .. M_n`` (n + 1, 4, 4): rigid transforms with translations within
    :data:`~qpik.robots.chain.MAX_LENGTH` per axis (checked all at once: linear in ``n``)."""
    arr = np.array(as_real_array("fixed", fixed, "an (n + 1, 4, 4) array of transforms"))
    if arr.shape != (n + 1, 4, 4):
        raise InvalidInputError(f"fixed must have shape ({n + 1}, 4, 4), got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr).reshape(n + 1, 16).all(axis=1))
    if bad.size:
        i = int(bad[0])
        raise InvalidInputError(
            f"fixed[{i}] (the transform before joint {i + 1}) must be finite, got "
            f"{short_repr(arr[i])}"
        )
    r = arr[:, :3, :3]
    eye, last = np.eye(3), np.array([0.0, 0.0, 0.0, 1.0])
    # np.allclose(R Rᵀ, I, atol=_RIGID_TOL) and np.allclose(last row, 0 0 0 1), all at once
    off = np.abs(np.einsum("kij,klj->kil", r, r) - eye) > _RIGID_TOL + 1e-5 * eye
    row = np.abs(arr[:, 3] - last) > 1e-8 + 1e-5 * last
    bad = np.flatnonzero(off.any(axis=(1, 2)) | (np.linalg.det(r) <= 0.0) | row.any(axis=1))
    if bad.size:
        i = int(bad[0])
        raise InvalidInputError(
            f"fixed[{i}] must be a rigid transform (orthonormal rotation, det +1, last row "
            f"0 0 0 1), got {short_repr(arr[i])}"
        )
    far = np.flatnonzero(np.abs(arr[:, :3, 3]).max(axis=1) > MAX_LENGTH)
    if far.size:
        i = int(far[0])
        raise InvalidInputError(
            f"fixed[{i}] translation must be within {MAX_LENGTH:g} m on each axis, got "
            f"{short_repr(arr[i, :3, 3])} m"
        )
    return np.ascontiguousarray(arr)


def unit_axis(axis: np.ndarray) -> np.ndarray | None:
    """``axis`` (3,) scaled to unit length, or ``None`` if it is zero or not finite. Scaled by
    its largest entry first, so that a tiny non-zero axis (``0 1e-300 0``) is a direction."""
    peak = float(np.abs(axis).max()) if axis.shape == (3,) else 0.0
    if not (math.isfinite(peak) and peak > 0.0):
        return None
    scaled = axis / peak
    return scaled / math.sqrt(float(scaled @ scaled))


def _check_axis(axis: object, n: int) -> np.ndarray:
    arr = np.array(as_real_array("axis", axis, "an (n, 3) array"))
    if arr.shape != (n, 3) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"axis must be finite with shape ({n}, 3), got shape {arr.shape}")
    peak = np.abs(arr).max(axis=1)
    bad = np.flatnonzero(peak == 0.0)
    if bad.size:
        raise InvalidInputError(f"axis[{int(bad[0])}] must be non-zero, got {arr[bad[0]]}")
    scaled = arr / peak[:, None]
    return np.ascontiguousarray(scaled / np.linalg.norm(scaled, axis=1)[:, None])


class TreeChain(CachedKinematics, FramesMixin):
    r"""Kinematics of a serial chain :math:`T(q) = M_0 X_1(q_1) M_1 \cdots X_n(q_n) M_n`.

    Parameters
    ----------
    fixed : (n + 1, 4, 4) array
        Fixed rigid transforms ``M_0 .. M_n`` (translations in metres).
    axis : (n, 3) array
        Joint axes in their joint frames (normalised here; non-zero).
    prismatic : (n,) bools
        ``True`` for a prismatic joint (``q_i`` in metres), ``False`` for a revolute or
        continuous one (``q_i`` in radians).
    limits : JointLimits
        Limits of the ``n`` joints (SI: rad or m, per joint type).
    joint_names : sequence of str, optional
        One name per joint, in the order of ``q`` (default ``joint1 .. jointN``).
    name : str
        A label for reports.
    compiled : bool, optional
        ``True``: the numba kernels (needs ``qpik[fast]``); ``False``: the same kernels as plain
        Python; ``None`` (default): compiled when numba is installed.

    Notes
    -----
    "World" is the frame ``M_0`` is expressed in: a URDF chain's ``base`` link.
    """

    def __init__(
        self,
        fixed: object,
        axis: object,
        prismatic: Sequence[bool] | np.ndarray,
        limits: JointLimits,
        *,
        joint_names: Sequence[str] | None = None,
        name: str = "tree_chain",
        compiled: bool | None = None,
    ) -> None:
        kinds = np.array(prismatic)
        if kinds.ndim != 1 or kinds.shape[0] < 1 or kinds.dtype != np.bool_:
            raise InvalidInputError(
                f"prismatic must be a non-empty 1-D sequence of bools, got {prismatic!r}"
            )
        n = int(kinds.shape[0])
        if not isinstance(limits, JointLimits):
            raise InvalidInputError(f"limits must be a JointLimits, got {type(limits).__name__}")
        if limits.n != n:
            raise InvalidInputError(f"limits are for {limits.n} joints but the chain has {n}")
        names = tuple(f"joint{i + 1}" for i in range(n)) if joint_names is None else joint_names
        if len(names) != n or len(set(names)) != n:
            raise InvalidInputError(f"joint_names must be {n} distinct names, got {names!r}")
        if compiled and not tree_kernels.HAVE_NUMBA:
            raise MissingDependencyError(
                "compiled=True needs numba, which is not installed; install it with "
                "`pip install 'qpik[fast]'`, or pass compiled=None to run the plain kernels"
            )
        self._fixed = _check_fixed(fixed, n)
        self._axis = _check_axis(axis, n)
        self._prismatic = np.ascontiguousarray(kinds)
        self.limits = limits
        self.joint_names: tuple[str, ...] = tuple(str(s) for s in names)
        self.name = str(name)
        self.compiled = tree_kernels.HAVE_NUMBA if compiled is None else bool(compiled)
        self._k = tree_kernels.compiled_kernels() if self.compiled else tree_kernels.plain_kernels()
        params = TreeArrays(self._fixed, self._axis, self._prismatic).packed()
        self._tip = TipCache(params, KIND_TREE, self.compiled, self.check_q)

    # ------------------------------------------------------------------ basics
    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self._prismatic.shape[0])

    @property
    def fixed(self) -> np.ndarray:
        """The fixed transforms ``M_0 .. M_n`` (n + 1, 4, 4) (a copy)."""
        return self._fixed.copy()

    @property
    def axis(self) -> np.ndarray:
        """Unit joint axes (n, 3), each in its joint frame (a copy)."""
        return self._axis.copy()

    @property
    def prismatic(self) -> np.ndarray:
        """(n,) bools, ``True`` for a prismatic joint (a copy)."""
        return self._prismatic.copy()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, n={self.n})"

    def _replace(self, *, limits: JointLimits, compiled: bool | None) -> TreeChain:
        return TreeChain(
            self._fixed,
            self._axis,
            self._prismatic,
            limits,
            joint_names=self.joint_names,
            name=self.name,
            compiled=compiled,
        )

    def with_limits(self, limits: JointLimits) -> TreeChain:
        """A copy with other joint limits."""
        return self._replace(limits=limits, compiled=self.compiled)

    def with_kernels(self, compiled: bool) -> TreeChain:
        """A copy that runs the compiled (``True``) or the plain Python (``False``) kernels."""
        return self._replace(limits=self.limits, compiled=compiled)

    def check_q(self, q: object, name: str = "q") -> np.ndarray:
        """Validate a joint vector: shape ``(n,)``, finite."""
        return check_vector(name, q, self.n)

    # ------------------------------------------------------------- kinematics
    def body_frames(self, q: object) -> LinkFrames:
        """The bodies' world frames, joint axes and points at ``q`` (:mod:`qpik.robots.frames`:
        body ``i`` is the child link of moving joint ``i``)."""
        q = self.check_q(q)
        n = self.n
        poses, axes, points = np.empty((n + 1, 4, 4)), np.empty((n, 3)), np.empty((n, 3))
        kernel = tree_frames_kernel if self.compiled else tree_frames_kernel.py_func
        kernel(q, self._fixed, self._axis, self._prismatic, poses, axes, points)
        return LinkFrames(poses, axes, points, self._prismatic.copy())

    def transform(self, q: object) -> np.ndarray:
        """Tip pose ``T(q)`` (4, 4): the same as :meth:`pose`."""
        return self.pose(q)

    def link_frames(self, q: object) -> np.ndarray:
        r"""World transforms along the chain at ``q`` (n + 2, 4, 4) [m]: the base (identity),
        joint ``i``'s frame :math:`M_0 X_1 M_1 \cdots X_{i-1} M_{i-1}` for ``i = 1..n`` (its
        origin on the joint's axis, a URDF joint's frame), and the tip (= :meth:`pose`)."""
        # joint i's frame is body i - 1's times M_{i-1}; the last one (body n times M_n) the tip
        joints = self.body_frames(q).poses @ self._fixed
        return np.concatenate([np.eye(4)[None], joints])

    def hessian(self, q: object) -> np.ndarray:
        r"""Positional kinematic Hessian ``H`` (n, 3, n), ``H[i] = ∂J/∂q_i``:
        :math:`H[i][:, j] = J_{\omega,\min(i,j)} \times J_{v,\max(i,j)}`
        (:mod:`qpik.compiled.tree_kernels`)."""
        out = np.empty((self.n, 3, self.n))
        self._k.position_hessian(np.array(self._tip(q).jacobian), out)
        return out

    # ------------------------------------------------------------- scenario support
    @property
    def base(self) -> np.ndarray:
        """(4, 4) transform whose translation is the first joint's origin [m] (rotation
        identity): the centre of the reach sphere of :meth:`reach`."""
        t = np.eye(4)
        t[:3, 3] = self._fixed[0, :3, 3]
        return t

    def reach(self) -> float:
        """Upper bound of ``‖x(q) − base‖`` [m]: ``Σ_{i ≥ 1} ‖t(M_i)‖`` plus the largest travel
        ``max(|q_min|, |q_max|)`` of each prismatic joint (``inf`` if one is unlimited)."""
        links = float(np.linalg.norm(self._fixed[1:, :3, 3], axis=1).sum())
        lim = self.limits
        travel = np.maximum(np.abs(lim.q_min), np.abs(lim.q_max))[self._prismatic]
        return links + float(travel.sum())
