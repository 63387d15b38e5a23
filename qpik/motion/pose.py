r"""The pose task of the online motion controller: samples, a held pose, the task reference.

A pose is a rigid transform ``X = [R p; 0 1]`` (4, 4) of the tip in the world frame. The
reference of a pose move or of a pose trajectory is a :class:`PoseSample`: the position ``p``
[m], the linear velocity ``ṗ`` [m/s], the orientation ``R`` and the angular velocity ``ω``
[rad/s], world frame. :class:`PoseReference` plugs the pose into the
:class:`~qpik.motion.reference.TaskReference` seam (``docs/design.md`` §10, §12):

.. math::

    x = X(q), \qquad
    e(X^*, X) = \begin{bmatrix} p^* - p \\ \mathrm{rotvec}(R^* R^T) \end{bmatrix}, \qquad
    u = K e(X_d, \hat X) - d, \qquad u_s = \dot x_d = [\dot p_d; \omega_d],

one QP step with a :class:`~qpik.tasks.PoseTask` (its gain 0 and its feed-forward ``u``, so the
feedback uses the estimate ``X̂`` rather than the model) whose scalable twist is ``u_s``, plus
the null-space term ``z``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .._optional import is_scipy_rotation
from ..errors import InvalidInputError
from ..tasks import ManipulabilityTask, PoseTask
from ..tasks.base import Task, TaskRows
from ..tasks.orientation import check_rotation
from ..tasks.pose import check_pose, pose_error

if TYPE_CHECKING:  # pragma: no cover
    from ..controller import QPController, StepResult
    from ..robots.protocol import Robot

__all__ = [
    "PoseHold",
    "PoseReference",
    "PoseSample",
    "PoseTrajectory",
    "check_pose",
    "pose_of",
    "pose_sample",
]


@dataclass(frozen=True)
class PoseSample:
    """One sample of a pose reference (world frame).

    Attributes
    ----------
    position : (3,) array
        ``p`` [m].
    velocity : (3,) array
        ``ṗ`` [m/s].
    orientation : (3, 3) array
        ``R`` (a rotation matrix).
    angular_velocity : (3,) array
        ``ω`` [rad/s], ``Ṙ = [ω]× R``.
    """

    position: np.ndarray
    velocity: np.ndarray
    orientation: np.ndarray
    angular_velocity: np.ndarray

    @property
    def transform(self) -> np.ndarray:
        """``[R p; 0 1]`` (4, 4)."""
        return pose_of(self.orientation, self.position)

    @property
    def twist(self) -> np.ndarray:
        """``[ṗ; ω]`` (6,) [m/s, rad/s]."""
        return np.concatenate([self.velocity, self.angular_velocity])


class PoseTrajectory(Protocol):
    """Anything with ``sample(t)`` whose result has ``position`` (3,) [m], ``velocity`` (3,)
    [m/s], ``orientation`` ((3, 3) or a scipy ``Rotation``) and ``angular_velocity`` (3,)
    [rad/s], world frame."""

    def sample(self, t: float) -> Any:
        """The reference at time ``t`` [s]."""


def pose_of(rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    """``[R p; 0 1]`` (4, 4) from ``R`` (3, 3) and ``p`` (3,) [m]."""
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = position
    return out


def pose_sample(sample: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(X, ẋ)``: the (4, 4) pose and the (6,) twist ``[ṗ; ω]`` of a trajectory's sample.

    Raises :class:`~qpik.errors.InvalidInputError` naming the missing attribute.
    """
    missing = [
        name
        for name in ("position", "velocity", "orientation", "angular_velocity")
        if not hasattr(sample, name)
    ]
    if missing:
        raise InvalidInputError(
            f"a pose trajectory's sample(t) must have position, velocity, orientation and "
            f"angular_velocity; {type(sample).__name__} has no {', '.join(missing)}"
        )
    rot = sample.orientation
    rot = rot.as_matrix() if is_scipy_rotation(rot) else np.asarray(rot, dtype=float)
    twist = np.concatenate(
        [
            np.asarray(sample.velocity, dtype=float),
            np.asarray(sample.angular_velocity, dtype=float),
        ]
    )
    return pose_of(rot, np.asarray(sample.position, dtype=float)), twist


@dataclass(frozen=True)
class PoseHold:
    """A pose reference resting at ``pose`` (4, 4): what tracking holds without a trajectory."""

    pose: np.ndarray

    def sample(self, t: float) -> PoseSample:
        """``(p, 0, R, 0)`` at any ``t`` [s]."""
        zero = np.zeros(3)
        return PoseSample(self.pose[:3, 3], zero, self.pose[:3, :3], zero)

    @classmethod
    def of(cls, position: object, rotation: object) -> PoseHold:
        """A hold at ``position`` (3,) [m] with ``rotation`` ((3, 3), or a scipy ``Rotation``)."""
        p = np.asarray(position, dtype=float)
        return cls(check_pose("pose", pose_of(check_rotation("rotation", rotation), p)))


@dataclass(frozen=True, eq=False)
class JointVelocityTerm(Task):
    """A given null-space velocity ``z`` (n,) [rad/s] as a task (``J = I``, ``u = z``)."""

    nullspace = True
    z: np.ndarray

    def compute(self, robot: Robot, q: np.ndarray) -> TaskRows:
        """``J = I``, ``u = z``."""
        n = q.shape[0]
        return TaskRows(np.eye(n), self.z, np.ones(n))


class PoseReference:
    """The pose task: ``x = X(q)`` (4, 4), ``e = [p* − p; rotvec(R* Rᵀ)]`` (6,) (module doc).

    Parameters
    ----------
    robot : robot
        Any object of the robot protocol (``pose``, ``pose_jacobian``).
    position_weight, orientation_weight : float
        Weights of the linear [1/(m/s)²] and angular [1/(rad/s)²] rows of the QP's pose task.
    """

    dim = 6

    def __init__(
        self, robot: Robot, *, position_weight: float = 1.0, orientation_weight: float = 1.0
    ) -> None:
        self.robot = robot
        self.position_weight = position_weight
        self.orientation_weight = orientation_weight

    def measure(self, q: np.ndarray) -> np.ndarray:
        """``X(q)`` (4, 4), the model's tip pose."""
        return np.asarray(self.robot.pose(q), dtype=float)

    def error(self, target: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``[p* − p; rotvec(R* Rᵀ)]`` (6,) [m, rad]."""
        return pose_error(target, x)

    @staticmethod
    def norms(e: np.ndarray) -> tuple[float, float]:
        """``(‖e_p‖ [m], ‖e_R‖ [rad])`` of a 6-vector error or twist."""
        return math.sqrt(float(e[:3] @ e[:3])), math.sqrt(float(e[3:] @ e[3:]))

    def chord(self, x0: np.ndarray, x1: np.ndarray, dt: float) -> np.ndarray:
        """``[p_1 − p_0; rotvec(R_1 R_0ᵀ)] / dt`` (6,): the twist that moves ``x0`` to ``x1``
        (both (4, 4)) in ``dt`` [s]."""
        return pose_error(x1, x0) / dt

    def drift(self, q: np.ndarray, v_prev: np.ndarray, dt: float) -> np.ndarray:
        r"""Second-order drift of one step at ``v_prev`` (6,) [m/s, rad/s].

        .. math:: d = \big(e(X(q + v dt), X(q)) - J(q)\, v\, dt\big) / dt

        ``J`` the (6, n) pose Jacobian: ``J v`` predicts the step's twist to first order.
        """
        if not np.any(v_prev):
            return np.zeros(6)
        step = v_prev * dt
        x0, x1 = self.measure(q), self.measure(q + step)
        return (pose_error(x1, x0) - self.robot.pose_jacobian(q) @ step) / dt

    def solve(
        self,
        controller: QPController,
        q: np.ndarray,
        v_prev: np.ndarray,
        u: np.ndarray,
        *,
        u_scalable: np.ndarray | None,
        a_prev: np.ndarray | None,
        damping: float | None,
        nullspace_gain: float | None,
        z: np.ndarray | None = None,
        reference: np.ndarray | None = None,
    ) -> StepResult:
        """One QP step with a :class:`~qpik.tasks.PoseTask` of velocity ``u`` (6,).

        With unit weights this is the controller's ``u`` form with the twist ``u`` (6,) and
        ``u_scalable``; otherwise a PoseTask whose gain is 0 and ``u`` its feed-forward (the
        feedback is in ``u``), ``u_s`` its scalable twist, ``reference`` (4, 4) its target
        (default ``X(q)``, unused at gain 0). The null-space term is ``z`` (n,) [rad/s] when
        given, else ``k ∇w`` with ``k = nullspace_gain`` (None: the controller's), as in the
        controller's ``u`` form. ``controller.config.priority == "strict"`` puts the pose task
        in a strict level and ``z`` in the last stage.
        """
        if self.position_weight == 1.0 and self.orientation_weight == 1.0:
            # the controller's u form with the 6-row twist: the same QP as the tasks form
            # (one PoseTask of unit weights, the null-space term), without building task
            # objects each cycle, and compiled where the controller's hot path takes it
            return controller.step(
                q, v_prev, u, z, a_prev=a_prev, u_scalable=u_scalable, damping=damping,
                nullspace_gain=nullspace_gain,
            )  # fmt: skip
        target = self.measure(q) if reference is None else reference
        pose = PoseTask(
            target,
            gain=0.0,
            position_weight=self.position_weight,
            orientation_weight=self.orientation_weight,
            feedforward=u,
            scalable=u_scalable,
        )
        tasks: list[Any] = [pose]
        if z is not None:
            tasks.append(JointVelocityTerm(np.asarray(z, dtype=float)))
        else:
            k = controller.config.nullspace_gain if nullspace_gain is None else nullspace_gain
            if k > 0.0:
                tasks.append(ManipulabilityTask(gain=k))
        levels: Any = [tasks] if controller.config.priority == "strict" else tasks
        return controller.step(q, v_prev, tasks=levels, a_prev=a_prev, damping=damping)
