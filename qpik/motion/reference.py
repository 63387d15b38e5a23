r"""What the online motion controller needs of a task and of a plan (docs/design.md §11, §12).

Three small interfaces keep :class:`~qpik.motion.online.ColdStart` independent of the task kind
and of the timing method:

* a **timed path** (:class:`PathTiming`): ``duration`` ``T`` [s] and ``sample(τ)`` giving the
  reference ``x_d(τ)`` and its path velocity ``ẋ_d(τ)`` for ``τ ∈ [0, T]`` (at rest outside);
* a **planner** (:data:`LinePlanner`): from the current joint position and the target, a
  :class:`PlannedPath` (the timed path, whether the line can be held, why not, the planned
  joint path's last point). The default (``DEFAULT_PLANNER`` of :mod:`qpik.motion.online`) is
  :func:`~qpik.motion.planner.time_optimal_line`: IK continuation along the line, time-optimal
  timing along its joint path;
* a **task reference** (:class:`TaskReference`; :class:`PositionReference`): how the task
  value is measured from the model (``x = x(q)``), how an error is formed (``e = x_d − x``,
  :math:`\|e\|` against the tolerance) and how a command is passed to the QP (``u`` and the
  scalable ``u_s``, both (3,)).

A pose task plugs into the same seam with ``measure(q) = (p, R)`` (a (4, 4) transform),
``error = [p* − p; rotvec(R* Rᵀ)]`` (docs/design.md §10), a planner moving ``p`` on the line and
``R`` by slerp on one time law, and a ``solve`` that passes the 6-vector commands to a pose task
of the QP: :class:`~qpik.motion.pose.PoseReference` and
:func:`~qpik.motion.pose_line.plan_pose_line` (:class:`~qpik.motion.pose_motion.PoseColdStart`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ..trajectory import TrajectorySample

if TYPE_CHECKING:  # pragma: no cover
    from ..controller import QPController, StepResult
    from ..robots.protocol import Robot


class PathTiming(Protocol):
    """A timed path: ``duration`` [s] and ``sample(τ)`` → ``(x_d, ẋ_d, ẍ_d)`` [m, m/s, m/s²]."""

    @property
    def duration(self) -> float:
        """``T`` [s]."""

    def sample(self, t: float) -> Any:
        """The reference at path time ``t`` [s]: a :class:`~qpik.trajectory.TrajectorySample`
        (a pose path's :class:`~qpik.motion.pose.PoseSample`)."""


class TaskTrajectory(Protocol):
    """Anything with ``sample(t)`` whose result has ``position`` and ``velocity`` (SI)."""

    def sample(self, t: float) -> Any:
        """The reference at time ``t`` [s]."""


@dataclass(frozen=True)
class PlannedPath:
    """A plan of the move from the current state to the target.

    Attributes
    ----------
    timing : PathTiming
        The timed straight path (used when ``feasible``).
    feasible : bool
        False when the line cannot be held within the position limits.
    reason : str
        Why the line is infeasible ("" when feasible).
    q_end : (n,) array
        Last point of the planned joint path [rad] (a seed for the fallback's IK).
    facts : mapping
        Planning facts for reports (segment length [m], Cartesian peaks, ...).
    joint_reference : callable or None
        ``τ ↦ (q_p(τ), q̇_p(τ))`` [rad], [rad/s]: the planned joint path on the same clock (the
        timing holds along it; the controller's null space follows it).
    """

    timing: PathTiming
    feasible: bool
    reason: str
    q_end: np.ndarray
    facts: Mapping[str, Any] = field(default_factory=dict)
    joint_reference: Callable[[float], tuple[np.ndarray, np.ndarray]] | None = None

    @property
    def duration(self) -> float:
        """Planned duration ``T`` [s]."""
        return float(self.timing.duration)


#: ``planner(robot, q, x_target, *, limits, speed_fraction, min_duration) -> PlannedPath``
LinePlanner = Callable[..., PlannedPath]


class TaskReference(Protocol):
    """How the online controller measures, compares and commands one task kind.

    ``dim`` is the command size (3 for a position, 6 for a pose twist); ``measure(q)`` the
    model's task value; ``error(target, x)`` the ``dim``-vector ``e`` whose norm meets the
    tolerance; ``solve(...)`` one QP step with the feedback ``u`` and the scalable ``u_s``.
    """

    dim: int

    def measure(self, q: np.ndarray) -> np.ndarray:
        """The model's task value at ``q``."""

    def error(self, target: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``e`` (dim,) from ``x`` to ``target``."""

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
    ) -> StepResult:
        """One QP step (``u_scalable``, ``a_prev``, ``damping``, ``nullspace_gain``, ``z``)."""


@dataclass(frozen=True)
class HoldReference:
    """A reference resting at ``position`` (3,) [m]: what tracking holds without a trajectory."""

    position: np.ndarray

    def sample(self, t: float) -> TrajectorySample:
        """``(x, 0, 0)`` at any ``t`` [s]."""
        zero = np.zeros_like(self.position)
        return TrajectorySample(self.position, zero, zero)


class PositionReference:
    """The position task: ``x = x(q)`` (3,) [m], ``e = x_d − x``, commands ``u, u_s`` (3,) [m/s].

    Parameters
    ----------
    robot : robot
        Any object of the robot interface (``position(q)``).
    """

    dim = 3

    def __init__(self, robot: Robot) -> None:
        self.robot = robot

    def measure(self, q: np.ndarray) -> np.ndarray:
        """``x(q)`` [m], the model's end-effector position."""
        return np.asarray(self.robot.position(q), dtype=float)

    def error(self, target: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``e = target − x`` [m]."""
        return target - x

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
    ) -> StepResult:
        """One QP step ``controller.step(q, v_prev, u, z, a_prev=..., u_scalable=..., ...)``."""
        return controller.step(
            q,
            v_prev,
            u,
            z,
            a_prev=a_prev,
            u_scalable=u_scalable,
            damping=damping,
            nullspace_gain=nullspace_gain,
        )
