r"""One forward pass for all the tasks of a step: :class:`TipKinematics` and its cache.

A robot may provide ``tip_kinematics(q) -> TipKinematics``: the tip pose, the world pose
Jacobian, :math:`w = \sqrt{\det(J_v J_v^T)}` and :math:`\nabla w` from one forward pass.
:class:`~qpik.robots.DHChain` and :class:`~qpik.robots.TreeChain` do, through the compiled kernel
:func:`qpik.compiled.kinematics.tip_kinematics_packed` (:class:`CachedKinematics`), and derive
every method of the :class:`~qpik.robots.Robot` protocol from it. The tasks ask for their
kinematics through :func:`pose_and_jacobian`, :func:`position_and_jacobian` and
:func:`manipulability_gradient`, which use ``tip_kinematics`` when the robot has it and the
individual methods (``pose``, ``pose_jacobian``, ``position``, ``jacobian``, ``kinematics``)
otherwise, so a robot without it works as before.

Cache rule
----------
A :class:`CachedKinematics` robot keeps its last result keyed on the *values* of ``q`` (its
bytes), not on the array's identity: the tasks of one step, and the controller's own
``kinematics(q)`` after them, share one forward pass, while a new ``q``, or the same array
changed in place, is computed afresh. The cached arrays are read-only (every caller of that
``q`` shares them); the protocol methods (``pose``, ``jacobian``, ...) return copies. One entry,
replaced as a whole, so threads sharing a robot at most recompute.

Subclasses
----------
A subclass that overrides one of the protocol methods (say ``jacobian``, to add a tool
offset) but not ``tip_kinematics`` has ``tip_kinematics = None``: the tasks then call its
methods, as they did before this method existed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..compiled import kinematics as _kin
from ..errors import InvalidInputError

_F64 = np.dtype(np.float64)
#: the protocol methods derived from ``tip_kinematics`` (see "Subclasses")
DERIVED = (
    "pose",
    "pose_jacobian",
    "position",
    "jacobian",
    "position_and_jacobian",
    "manipulability",
    "manipulability_gradient",
    "kinematics",
)


@dataclass(frozen=True)
class TipKinematics:
    """The tip's kinematics at one ``q`` (read-only arrays).

    Attributes
    ----------
    pose : (4, 4) array
        World pose ``[R p; 0 1]`` of the tip [m].
    jacobian : (6, n) array
        World Jacobian ``[J_v; J_ω]`` at the tip point (LOCAL_WORLD_ALIGNED) [m/rad; rad/rad].
    w : float
        Manipulability ``sqrt(det(J_v J_vᵀ))`` [m³].
    grad : (n,) array
        ``∇w`` [m³/rad].
    """

    pose: np.ndarray
    jacobian: np.ndarray
    w: float
    grad: np.ndarray

    @property
    def position(self) -> np.ndarray:
        """``p`` (3,) [m], a view of :attr:`pose`."""
        return self.pose[:3, 3]

    @property
    def position_jacobian(self) -> np.ndarray:
        """``J_v`` (3, n) [m/rad], a view of :attr:`jacobian`."""
        return self.jacobian[:3]


class TipCache:
    """:func:`~qpik.compiled.kinematics.tip_kinematics_packed` of one robot, with the last
    result kept for the same ``q`` values (module doc).

    Parameters
    ----------
    params : (p,) array
        The robot's packed parameters (:meth:`~qpik.compiled.chain_arrays.DHArrays.packed` or
        :meth:`~qpik.compiled.chain_arrays.TreeArrays.packed`), only read.
    kind : int
        :data:`~qpik.compiled.kinematics.KIND_DH` or :data:`~qpik.compiled.kinematics.KIND_TREE`.
    compiled : bool
        The numba kernel, or the same source as plain Python.
    check_q : callable
        The robot's validator, raising for a wrong shape or a non-finite entry.
    """

    def __init__(
        self, params: np.ndarray, kind: int, compiled: bool, check_q: Callable[[object], Any]
    ) -> None:
        self._params = np.ascontiguousarray(params, dtype=float)
        self._kind = int(kind)
        self._compiled = bool(compiled)
        if compiled:
            self._kernel = _kin.tip_kinematics_packed
        else:
            self._kernel = _kin.plain_kernels().tip_kinematics_packed
        self._check_q = check_q
        self._last: tuple[bytes, TipKinematics] | None = None

    def __getstate__(self) -> tuple:
        """Pickled without the kernel (found again on load) and without the cached pass."""
        return self._params, self._kind, self._compiled, self._check_q

    def __setstate__(self, state: tuple) -> None:
        type(self).__init__(self, *state)

    def __call__(self, q: object) -> TipKinematics:
        """:class:`TipKinematics` at ``q`` (n,) [rad or m]."""
        if q.__class__ is not np.ndarray or q.dtype is not _F64 or q.strides != (8,):
            q = np.array(self._check_q(q), dtype=float)
        elif not q.flags.writeable:
            q = q.copy()
        key = q.tobytes()
        last = self._last
        if last is not None and last[0] == key:
            return last[1]
        n = q.shape[0]
        out = np.empty(28 + 20 * n)  # tip_size(n)
        w = self._kernel(q, self._params, self._kind, out)
        if w != w:  # nan: a wrong length or a non-finite entry
            self._check_q(q)  # raises, naming the value
            raise InvalidInputError(f"q must have {n} finite entries, got {q!r}")
        out.flags.writeable = False
        kin = TipKinematics(
            out[:16].reshape(4, 4), out[16 : 16 + 6 * n].reshape(6, n), float(w),
            out[16 + 6 * n : 16 + 7 * n],
        )  # fmt: skip
        self._last = (key, kin)
        return kin


class CachedKinematics:
    """The :class:`~qpik.robots.Robot` protocol's kinematics from one cached forward pass.

    A subclass sets ``self._tip`` (a :class:`TipCache`) and ``self.check_q``; it inherits
    :meth:`tip_kinematics` and the methods below, each a copy of the cached arrays.
    """

    _tip: TipCache

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        own = vars(cls)
        if "tip_kinematics" not in own and any(name in own for name in DERIVED):
            # hand-written pose methods: no shared pass (a method set to None, hence setattr)
            setattr(cls, "tip_kinematics", None)  # noqa: B010

    def tip_kinematics(self, q: object) -> TipKinematics:
        """Tip pose, world Jacobian, ``w`` and ``∇w`` at ``q`` (n,) from one forward pass
        (read-only arrays, cached for the same ``q`` values: module doc)."""
        return self._tip(q)

    def pose(self, q: object) -> np.ndarray:
        """World pose of the tip (4, 4) [m]."""
        return self._tip(q).pose.copy()

    def pose_jacobian(self, q: object) -> np.ndarray:
        """World Jacobian of the tip ``[J_v; J_ω]`` (6, n) at the tip point, world axes
        (LOCAL_WORLD_ALIGNED) [m/rad; rad/rad]."""
        return self._tip(q).jacobian.copy()

    def pose_and_jacobian(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """``(pose(q), pose_jacobian(q))`` from one forward pass."""
        kin = self._tip(q)
        return kin.pose.copy(), kin.jacobian.copy()

    def position(self, q: object) -> np.ndarray:
        """Tip position ``x(q)`` (3,) [m]."""
        return self._tip(q).pose[:3, 3].copy()

    def jacobian(self, q: object) -> np.ndarray:
        """Position Jacobian ``J(q) = ∂x/∂q`` (3, n) [m/rad]."""
        return self._tip(q).jacobian[:3].copy()

    def position_and_jacobian(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """``(x(q), J(q))`` from one forward pass."""
        kin = self._tip(q)
        return kin.pose[:3, 3].copy(), kin.jacobian[:3].copy()

    def manipulability(self, q: object) -> float:
        """Yoshikawa manipulability ``w = sqrt(det(J Jᵀ))`` [m³]."""
        return self._tip(q).w

    def manipulability_gradient(self, q: object) -> np.ndarray:
        """Analytic ``∇w(q)`` (n,) [m³/rad]
        (:func:`qpik.compiled.dh_kernels.manipulability_gradient`, finite at singularities)."""
        return self._tip(q).grad.copy()

    def kinematics(self, q: object) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """``(x, J, w, ∇w)`` from one forward pass: what a controller step needs."""
        kin = self._tip(q)
        return kin.pose[:3, 3].copy(), kin.jacobian[:3].copy(), kin.w, kin.grad.copy()


# ------------------------------------------------------------------ what the tasks call
def _tip_of(robot: Any) -> Callable[[object], TipKinematics] | None:
    return getattr(robot, "tip_kinematics", None)


def is_compiled_pass(robot: Any) -> bool:
    """Whether ``robot``'s ``tip_kinematics`` is :class:`CachedKinematics`'s own (the compiled
    pass, whose arrays have the robot's shapes and finite values), not a user's."""
    return getattr(type(robot), "tip_kinematics", None) is CachedKinematics.tip_kinematics


def tip_pose(robot: Any, q: np.ndarray) -> np.ndarray:
    """The tip pose (4, 4): from ``robot.tip_kinematics(q)`` if the robot has it, else
    ``robot.pose(q)``."""
    tip = _tip_of(robot)
    return robot.pose(q) if tip is None else tip(q).pose


def pose_and_jacobian(robot: Any, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(pose (4, 4), [J_v; J_ω] (6, n))``: ``robot.tip_kinematics(q)`` if the robot has it,
    else ``robot.pose(q), robot.pose_jacobian(q)``."""
    tip = _tip_of(robot)
    if tip is None:
        return robot.pose(q), robot.pose_jacobian(q)
    kin = tip(q)
    return kin.pose, kin.jacobian


def position_and_jacobian(robot: Any, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(x (3,), J_v (3, n))``: from ``robot.tip_kinematics(q)`` if the robot has it, else
    ``robot.position(q), robot.jacobian(q)``."""
    tip = _tip_of(robot)
    if tip is None:
        return robot.position(q), robot.jacobian(q)
    kin = tip(q)
    return kin.pose[:3, 3], kin.jacobian[:3]


def manipulability_gradient(robot: Any, q: np.ndarray) -> np.ndarray:
    """``∇w`` (n,): from ``robot.tip_kinematics(q)`` if the robot has it, else
    ``robot.kinematics(q)[3]``."""
    tip = _tip_of(robot)
    return robot.kinematics(q)[3] if tip is None else tip(q).grad
