r"""Pose task: the tool's position and orientation toward a target pose (a ``FrameTask``).

.. math::

    e = \begin{bmatrix} p^* - p \\ \mathrm{rotvec}(R^* R^T) \end{bmatrix}, \qquad
    J = \begin{bmatrix} J_v \\ J_\omega \end{bmatrix}, \qquad
    u = \dot x^* + K e ,

world frame, linear first (``J = robot.pose_jacobian(q)``, LOCAL_WORLD_ALIGNED at the tip
point), ``ẋ* = [ṗ*; ω*]`` an optional feed-forward twist. For small errors ``ė ≈ ẋ* − J v``.
The rotation error is the shorter rotation; near π see :mod:`qpik.tasks.orientation`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from scipy.linalg import block_diag

from .._validation import as_real_array, short_repr
from ..compiled.jit import jit
from ..compiled.rotation_kernels import pose_error_kernel
from ..compiled.task_rows import KIND_POSE
from ..errors import InvalidInputError
from ..robots.chain import MAX_LENGTH
from ..robots.tip import is_compiled_pass, pose_and_jacobian, tip_pose
from .base import (
    CheckedRows,
    CompiledSpec,
    Driven,
    Task,
    TaskRows,
    check_gain,
    check_optional_vector,
    check_point,
    check_weight,
    constant,
    overwrite,
    weight_spec,
)
from .orientation import as_matrix, check_rotation, rotation_kernel

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot


def check_pose(name: str, target: object) -> np.ndarray:
    """A rigid transform (4, 4): last row ``0 0 0 1``, rotation block a proper rotation,
    translation within 100 m per axis (:func:`~qpik.tasks.base.check_point`)."""
    t = as_real_array(name, target, "a (4, 4) transform")
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise InvalidInputError(f"{name} must be a finite (4, 4) transform, got {short_repr(t)}")
    if not np.array_equal(t[3], [0.0, 0.0, 0.0, 1.0]):
        raise InvalidInputError(f"{name} must have last row [0, 0, 0, 1], got {t[3]}")
    check_point(f"{name}[:3, 3]", t[:3, 3])
    out = np.eye(4)
    out[:3, :3] = check_rotation(f"{name}[:3, :3]", t[:3, :3])
    out[:3, 3] = t[:3, 3]
    return out


@jit()
def pose_kernel(t, out):
    """``out`` = the transform ``t`` (4, 4) with its rotation re-orthonormalised
    (:func:`~qpik.tasks.orientation.rotation_kernel`) and ``True`` if ``t`` is finite, its last
    row ``0 0 0 1``, its translation within ``MAX_LENGTH`` and its rotation block within
    ``ORTHONORMAL_TOL`` of a rotation; else
    ``False`` and ``out`` unchanged."""
    for r in range(3):
        if not abs(t[r, 3]) <= MAX_LENGTH:  # NaN too
            return False
    if t[3, 0] != 0.0 or t[3, 1] != 0.0 or t[3, 2] != 0.0 or t[3, 3] != 1.0:
        return False
    if not rotation_kernel(t, out):
        return False
    for r in range(3):
        out[r, 3] = t[r, 3]
    return True


def _block_weight(position: np.ndarray, orientation: np.ndarray) -> np.ndarray:
    if position.ndim == 1 and orientation.ndim == 1:
        return np.concatenate([position, orientation])
    as_mat = [w if w.ndim == 2 else np.diag(w) for w in (position, orientation)]
    return block_diag(*as_mat)


@dataclass(frozen=True, eq=False)
class PoseTask(Driven, Task):
    """Drive the tip pose to ``target`` (module doc).

    One task can serve a whole run: :meth:`set_target`, :meth:`set_feedforward` and
    :meth:`set_scalable` change it in place for the next ``compute`` (checked as by the
    constructor, no allocation); :meth:`with_target` makes a new task instead. The fields are
    read-only views of the task's own arrays (they show the values set later).

    Parameters
    ----------
    target : (4, 4) array
        Target pose ``[R* p*; 0 1]`` of the tip, world frame [m].
    gain : float
        ``K`` [1/s], for both parts.
    position_weight : float, (3,) or (3, 3)
        Weight of the linear rows [1/(m/s)²].
    orientation_weight : float, (3,) or (3, 3)
        Weight of the angular rows [1/(rad/s)²].
    feedforward : (6,) array, optional
        ``ẋ* = [ṗ*; ω*]`` [m/s, rad/s].
    scalable : (6,) array, optional
        Feed-forward twist scaled by the step's ``s`` (first level only), e.g. the path
        velocity of a motion whose timing the box may slow down.
    """

    target: Any
    gain: float = 1.0
    position_weight: Any = 1.0
    orientation_weight: Any = 1.0
    feedforward: Any = None
    scalable: Any = None
    _FF_SIZE: ClassVar[int] = 6
    _TARGET_SIZE: ClassVar[int] = 16

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "target", constant(check_pose("PoseTask.target", self.target)))
        set_(self, "gain", check_gain("PoseTask.gain", self.gain))
        for name in ("position_weight", "orientation_weight"):
            set_(self, name, constant(check_weight(f"PoseTask.{name}", getattr(self, name), 3)))
        for name in ("feedforward", "scalable"):
            value = check_optional_vector(f"PoseTask.{name}", getattr(self, name), 6)
            set_(self, name, constant(value))
        weight = _block_weight(self.position_weight, self.orientation_weight)
        set_(self, "_weight", constant(weight))
        self._start_live()

    if TYPE_CHECKING:  # set by __post_init__, not a dataclass field at run time
        _weight: np.ndarray = field(init=False, repr=False)

    @property
    def weight(self) -> np.ndarray:
        """The (6,) or (6, 6) weight, position block first."""
        return self._weight

    def set_target(self, target: object) -> None:
        """Move the target to ``[R* p*; 0 1]`` (4, 4) [m] (checked as by the constructor: a
        rigid transform, rotation re-orthonormalised), in place. A C-contiguous float64 target
        is checked and written in one kernel call."""
        t, buf = target, self.target.base
        fast = (
            t.__class__ is np.ndarray
            and t.dtype == np.float64
            and t.shape == (4, 4)
            and t.flags.c_contiguous
            and buf.__class__ is np.ndarray
            and buf.flags.writeable
        )
        if not (fast and pose_kernel(t, buf)):
            overwrite(self, "target", check_pose("PoseTask.target", target))
        self._live_target()

    def compiled_spec(self, n: int) -> CompiledSpec | None:
        """The task for the compiled step (:class:`~qpik.tasks.base.CompiledSpec`); ``None``
        for a subclass with its own ``compute``."""
        if type(self).compute is not PoseTask.compute:
            return None
        return weight_spec(KIND_POSE, self.gain, self._weight, self._live)

    def error(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        """``[p* − p; rotvec(R* Rᵀ)]`` (6,) [m, rad]."""
        return pose_error(self.target, tip_pose(robot, q))

    def compute(self, robot: Robot, q: np.ndarray) -> TaskRows:
        """``J = [J_v; J_ω]`` (6, n), ``u = ẋ* + K e``."""
        pose, jac = pose_and_jacobian(robot, q)
        u = np.empty(6)
        pose_error_kernel(self.target, as_matrix("robot.pose(q)", pose, (4, 4)), u)
        u *= self.gain
        if self.feedforward is not None:
            u += self.feedforward
        rows = CheckedRows if is_compiled_pass(robot) else TaskRows
        return rows(jac, u, self._weight, self.scalable)


def pose_error(target: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``[p* − p; rotvec(R* Rᵀ)]`` (6,) of ``pose`` (4, 4) against ``target`` (4, 4)."""
    out = np.empty(6)
    pose_error_kernel(as_matrix("target", target, (4, 4)), as_matrix("pose", pose, (4, 4)), out)
    return out
