"""What one cycle of :class:`~qpik.motion.online.ColdStart` returns: phase, status, command kind.

:class:`MotionStep` is the cycle's result; the enums say what the controller is doing
(:class:`MotionPhase`), how the move is going (:class:`MotionStatus`, none is an error) and
what produced the command (:class:`CommandKind`).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    import numpy as np

    from ..controller import StepResult


class MotionPhase(Enum):
    """What the controller is doing this cycle."""

    COLD_START = "cold_start"  #: moving to the trajectory's start
    HANDOVER = "handover"  #: tracking, while the trajectory clock ramps in and λ, k blend
    TRACKING = "tracking"  #: tracking the trajectory at its nominal clock
    STOPPING = "stopping"  #: braking to rest after :meth:`ColdStart.stop`


class MotionStatus(Enum):
    """How the move is going or how it ended (none is an error)."""

    WORKING = "working"  #: the move is under way (or braking before it is planned)
    #: the move is being planned, a bounded piece per cycle, while the arm holds at rest
    PLANNING = "planning"
    CONVERGED = "converged"  #: the path is done and ``‖x_start − x̂‖ < ε``
    TIME_CAPPED = "time_capped"  #: the move hit its time cap; tracking took over
    #: the line cannot be held; a bounded joint-space move was executed instead
    LINE_INFEASIBLE = "line_infeasible"
    BRAKING = "braking"  #: :meth:`ColdStart.stop` was called; braking
    #: the actuator lag is being identified before the plan (``actuator_lag="identify"``)
    IDENTIFYING = "identifying"
    STOPPED = "stopped"  #: at rest after :meth:`ColdStart.stop`


class CommandKind(Enum):
    """What produced a cycle's command."""

    QP = "qp"  #: the QP (move along the line, or tracking)
    JOINT_MOVE = "joint_move"  #: the joint-space fallback of an infeasible line
    BRAKE = "brake"  #: braking before a new plan, or after :meth:`ColdStart.stop`
    HOLD = "hold"  #: holding at rest inside the box while the move is planned
    IDENTIFY = "identify"  #: the excitation that identifies the actuator lag


@dataclass(frozen=True)
class MotionStep:
    """One cycle's output of :class:`ColdStart`.

    Attributes
    ----------
    v : (n,) array
        Joint-velocity command [rad/s], finite and inside the controller's box.
    phase : MotionPhase
    status : MotionStatus
    progress : float
        ``τ / T`` of the move [1] (1 after it).
    duration : float
        Planned duration ``T`` of the move [s].
    scale : float
        The QP's task scale ``s`` [1] (1 when no feed-forward was scaled).
    reference : (3,) array
        The reference ``x_d`` of this cycle [m].
    target : (3,) array
        What the controller synchronises to: ``x_start`` during the move, ``x_d`` after [m].
    error : float
        ``‖target − x̂‖`` [m].
    kind : CommandKind
        What produced ``v``.
    step : StepResult or None
        The QP's result (None unless ``kind`` is ``QP``). With an actuator model
        (:mod:`qpik.motion.actuator`) it is the result of the command sent: ``step.v`` is ``v``
        (the plan's velocity compensated and clipped into ``step.box``, the command's own box),
        ``step.status`` ``BOUND_LIMITED`` when that command is at an edge of the box.
    solve_time : float
        Wall time of this cycle [s].
    plan_time : float
        Wall time of this cycle's share of the planning [s] (0 when it did not plan).
    plan_step : StepResult or None
        With an actuator model, the plan QP's own result (under the reduced limits, its ``v``
        the motion the compensated command makes the joints follow); None without one.
    clipped : bool
        With an actuator model: the box clipped the compensated command by more than
        ``ACTIVE_TOL`` (the lag's inverse asked for more than the box allows; the next cycles
        make it up).
    """

    v: np.ndarray
    phase: MotionPhase
    status: MotionStatus
    progress: float
    duration: float
    scale: float
    reference: np.ndarray
    target: np.ndarray
    error: float
    kind: CommandKind
    step: StepResult | None
    solve_time: float
    plan_time: float = 0.0
    plan_step: StepResult | None = None
    clipped: bool = False
