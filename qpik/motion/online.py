r"""The bounded cold start and the handover as an online controller (docs/design.md §6, §12).

:class:`ColdStart` is called once per control cycle from the user's own loop, with the current
state, like a trajectory generator's ``update()``: it owns no plant, no loop and no log. Each
cycle of the move (phase :attr:`MotionPhase.COLD_START`):

1. read the state ``(q, v_prev[, a_prev], x̂)``; ``x̂ = x(q)`` when no measurement is given;
2. sample the plan at the path clock ``τ``: ``x_d(τ), ẋ_d(τ)``;
3. solve the QP with the feedback ``u = K (x_d − x̂) − d`` (``d`` the second-order drift of a
   step, :func:`~qpik.motion.commands.step_drift`), the *scalable* feed-forward
   ``u_s = (x_d(τ + dt) − x_d(τ)) / dt ≈ ẋ_d`` (the reference's chord over the step) and the
   null-space term (:func:`~qpik.motion.commands.posture_term`): the QP's scale
   ``s ∈ [0, 1]`` slows the path down along the line instead of leaving it when the joint box
   saturates;
4. advance ``τ ← min(τ + g s̃ dt, T)``.

Path following (opt-in, ``path_tolerance`` / ``max_lead``; ``g = 1`` without them):
``g ∈ [0, 1]`` comes from the measured state ``x̂`` projected on the line
(:meth:`~qpik.motion.move_phase.MovePhase.path_gate`): 1 while ``x̂`` is within
``path_tolerance`` of the line, down to 0 at twice that, so the clock slows and then holds
while the feedback brings the arm back onto the line, and 0 while the plan leads the measured
progress by more than ``max_lead``. The time-optimal timing stays the clock's upper bound; on
an ideal plant the measured state follows the reference to ~1e-8 m and ``g = 1``: the same
timing.

Actuator model (opt-in, ``actuator_lag``; :mod:`qpik.motion.actuator`): the plan and the QP
run under the limits the lag's compensation leaves, the QP's velocity goes through the lag's
exact discrete inverse (then clipped into the command's box), and the feedback compares ``x̂``
with the lagged reference, so the *executed* motion holds the line and the limits.

Planning: a move is planned at construction (``q`` given) or over the first cycles, a bounded
piece of work per cycle (:mod:`qpik.motion.planning`) while the command holds rest inside the
box (status :attr:`MotionStatus.PLANNING`; an infeasible line is reported as
:attr:`MotionStatus.LINE_INFEASIBLE` as soon as the continuation fails, while the fallback's IK
is still planned). Each :class:`MotionStep` reports its planning wall time (``plan_time``);
:meth:`ColdStart.info` the totals (``plan_time``, ``plan_cycles``, ``plan_work``).

The second-order drift is ``d = (x(q + v_prev dt) − x(q) − J v_prev dt) / dt``; the null space
follows the planned joint path, ``z = f (q̇_p + K_p (q_p − q)) + k ρ ∇w``.

No stall (the path clock's rule), time cap and infeasible line: :mod:`qpik.motion.move`.

Handover (phase :attr:`MotionPhase.HANDOVER`, then :attr:`MotionPhase.TRACKING`): tracking
starts in the cycle the move ends (:mod:`qpik.motion.tracking`, :mod:`qpik.motion.handover`).
:meth:`ColdStart.retarget` and a first call from a moving state brake inside the box first,
then plan from rest; :meth:`ColdStart.stop` brakes to rest (phase
:attr:`MotionPhase.STOPPING`, :mod:`qpik.motion.braking`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._validation import check_scalar, check_vector
from ..errors import InvalidInputError
from ..tasks.base import check_point
from .actuator import lag_model, plan_controller
from .braking import BrakingPhase
from .cycle import CycleReport
from .handover import HANDOVERS
from .identify_phase import IdentifyPhase
from .move import LineMove
from .move_phase import MovePhase
from .planner import time_optimal_line
from .planning import Planning
from .reference import (
    HoldReference,
    LinePlanner,
    PlannedPath,
    PositionReference,
    TaskReference,
    TaskTrajectory,
)
from .step import MotionPhase, MotionStatus, MotionStep
from .tracking import TrackingPhase, check_trajectory

if TYPE_CHECKING:  # pragma: no cover
    from ..controller import QPController
    from .config import ColdStartConfig

#: the planner of the straight move (the one place to swap the timing method)
DEFAULT_PLANNER: LinePlanner = time_optimal_line

#: work units of planning per cycle (:mod:`qpik.motion.planning`: an IK iteration is one, a
#: timing stage sixteen)
PLANNING_BUDGET = 16
#: wall time per cycle after which no further piece of planning starts [s]
PLANNING_TIME = 4e-4


def _optional_positive(name: str, value: float | None) -> float | None:
    """``value`` > 0 [m] checked; None (off) kept."""
    return None if value is None else check_scalar(name, value, low=0.0, low_open=True)


#: ``np.shape`` of any input (the type checker's view: it takes objects of every type)
_shape: Callable[[Any], tuple[int, ...]] = np.shape


class ColdStart(CycleReport, MovePhase, BrakingPhase, TrackingPhase, IdentifyPhase):
    """Online cold start, handover and tracking (module doc).

    The braking and the tracking cycles come from :class:`~qpik.motion.braking.BrakingPhase`
    and :class:`~qpik.motion.tracking.TrackingPhase`.

    Parameters
    ----------
    controller : QPController
        The QP controller (its robot, limits, ``dt`` [s], ``scale_weight``; its own ``damping``
        and ``nullspace_gain`` are the tracking values).
    start : (3,) array
        The trajectory's start ``x_start`` [m].
    trajectory : object with ``sample(t)``, optional
        The reference to track after the handover (``position`` [m], ``velocity`` [m/s]); its
        time 0 is the handover. None holds ``start``.
    gain : float
        Feedback gain ``K`` [1/s].
    tolerance : float
        ``ε`` [m]: the move converges when the path is done and ``‖x_start − x̂‖ < ε``.
    damping : float
        ``λ`` during the move [m].
    nullspace_gain : float
        ``k`` during the move [rad/s per m³/rad].
    speed_fraction : float
        ``η``: share of the joint limits the plan uses [1], in ``(0, 1]`` (1: the full limits,
        which the box guarantees; for a margin, lower the limits or ``η``).
    time_cap : float
        Hard cap on the move [s].
    handover : {"smooth", "linear"}
    blend_time : float
        ``λ, k`` interpolation after the handover [s].
    ramp_time : float
        Ramp-in of the trajectory clock [s].
    posture_gain : float
        ``K_p`` [1/s] of the null-space pull towards the planned joint path (0: none).
    q : (n,) array, optional
        The current joint position [rad], to plan at construction, in one call (tens of ms
        with :func:`~qpik.motion.planner.time_optimal_line`; ``experiments/plan_realtime.py``
        measures it). Without it the move is planned over the first cycles: a bounded piece
        per cycle while the arm holds rest (status ``PLANNING``, command kind ``HOLD``). The
        time cap counts from the plan.
    planner : callable, optional
        ``planner(robot, q, x_target, *, limits, speed_fraction, min_duration) -> PlannedPath``
        (default :data:`DEFAULT_PLANNER`). With a ``steps`` attribute (its incremental form,
        :mod:`qpik.motion.planning`) it is run over cycles; otherwise in one cycle.
    planning_budget : int
        Work units of planning per cycle, >= 1 (:mod:`qpik.motion.planning`: one IK iteration
        is one unit, one timing stage sixteen; at least one piece is done per cycle).
    planning_time : float or None
        Wall time of planning per cycle after which no further piece starts [s] (None: the
        work budget only).
    path_tolerance : float or None
        ``δ_0`` [m] of the path-following gate (module doc): the clock slows once the measured
        distance to the line exceeds it and holds at twice it. None (default): off.
    max_lead : float or None
        The clock holds while the plan leads the measured progress along the line by more than
        this [m]. None (default): off.
    actuator_lag : float, (n,) array or "identify", optional
        The joints' first-order lag ``T_j`` [s] (:mod:`qpik.motion.actuator`): the move is
        planned within the limits left by the lag's compensation, the command compensated, and
        the feedback compares ``x̂`` with the lagged reference. ``"identify"``: identified
        first, from a short excitation at the home (:mod:`qpik.motion.identify_phase`; ``step``
        then needs ``q_measured``), the move planned after it. None (default): the command is
        taken for the motion.
    reference_lag : float, optional
        ``T_r`` [s]: the common lag the compensated joints keep behind the plan (default the
        largest ``T_j``; 0: full compensation). Only with ``actuator_lag``.

    Examples
    --------
    One call per control cycle, from the arm's state (here an ideal position-controlled arm)::

        motion = ColdStart(QPController(robot, ControllerConfig(dt=1e-3)), x_start)
        q, v = q_home, np.zeros(robot.n)
        while motion.phase is not MotionPhase.TRACKING:
            out = motion.step(q, v)  # or step(q, v, x_measured=x_hat, a_prev=a)
            v = out.v  # [rad/s], inside the joint box
            q = q + v * 1e-3
    """

    #: the plan and clocks of one move (a pose move samples poses)
    move_type: type[LineMove] = LineMove

    #: the class a ``start`` of a given shape makes (a (4, 4) pose: ``PoseColdStart``, which
    #: registers itself here when :mod:`qpik.motion` is imported)
    variants: ClassVar[dict[tuple[int, ...], type[ColdStart]]] = {}
    #: the result type of a cycle
    step_type: ClassVar[type[MotionStep]] = MotionStep

    def __new__(cls, controller: QPController, start: object, **options: Any) -> ColdStart:
        """A (4, 4) ``start`` makes a :class:`~qpik.motion.pose_motion.PoseColdStart`."""
        if cls is ColdStart:
            return super().__new__(ColdStart.variants.get(_shape(start), cls))
        return super().__new__(cls)

    def __init__(
        self,
        controller: QPController,
        start: object,
        *,
        trajectory: TaskTrajectory | None = None,
        gain: float = 50.0,
        tolerance: float = 1e-4,
        damping: float = 1e-3,
        nullspace_gain: float = 300.0,
        speed_fraction: float = 1.0,
        time_cap: float = 10.0,
        handover: str = "smooth",
        blend_time: float = 0.05,
        ramp_time: float = 0.5,
        posture_gain: float = 10.0,
        q: object | None = None,
        planner: LinePlanner | None = None,
        planning_budget: int = PLANNING_BUDGET,
        planning_time: float | None = PLANNING_TIME,
        path_tolerance: float | None = None,
        max_lead: float | None = None,
        actuator_lag: object | None = None,
        reference_lag: float | None = None,
    ) -> None:
        # the actuator model first: a bad one is reported before any state is set
        self.actuator = lag_model(
            controller, *self._setup_identify(controller, actuator_lag, reference_lag)
        )
        self.controller = controller
        self.robot = controller.robot
        self._n = int(self.robot.n)
        self.dt = float(controller.config.dt)
        self.limits = controller.limits
        #: the limits the plan and its QP use (the box's, less the lag compensation's share)
        lag = self.actuator
        self.plan_limits = self.limits if lag is None else lag.limits(self.limits)
        self._plan_controller = plan_controller(controller, self.plan_limits)
        self.task: TaskReference = PositionReference(self.robot)
        target = check_point("start", start)
        check_trajectory(trajectory)
        self.gain = check_scalar("gain", gain, low=0.0)
        self.tolerance = check_scalar("tolerance", tolerance, low=0.0, low_open=True)
        self.damping = check_scalar("damping", damping, low=0.0)
        self.nullspace_gain = check_scalar("nullspace_gain", nullspace_gain, low=0.0)
        self.speed_fraction = check_scalar(
            "speed_fraction", speed_fraction, low=0.0, high=1.0, low_open=True
        )
        self.time_cap = check_scalar("time_cap", time_cap, low=0.0, low_open=True)
        if handover not in HANDOVERS:
            raise InvalidInputError(f"handover must be 'smooth' or 'linear', got {handover!r}")
        self.handover = handover
        self.blend_time = check_scalar("blend_time", blend_time, low=0.0)
        self.ramp_time = check_scalar("ramp_time", ramp_time, low=0.0)
        self.posture_gain = check_scalar("posture_gain", posture_gain, low=0.0)
        if isinstance(planning_budget, bool) or not isinstance(planning_budget, (int, np.integer)):
            raise InvalidInputError(
                f"planning_budget must be an integer >= 1 [work units], got {planning_budget!r}"
            )
        if planning_budget < 1:
            raise InvalidInputError(
                f"planning_budget must be an integer >= 1 [work units], got {planning_budget!r}"
            )
        self.planning_budget = int(planning_budget)
        self.planning_time = (
            None
            if planning_time is None
            else check_scalar("planning_time", planning_time, low=0.0, low_open=True)
        )
        self._plan_stats: dict[str, Any] = {}
        #: the path-following gate (MovePhase.path_gate), off when None
        self.path_tolerance = _optional_positive("path_tolerance", path_tolerance)
        self.max_lead = _optional_positive("max_lead", max_lead)
        self._t0 = 0.0  # wall clock at the start of the current cycle [s]
        q0 = None if q is None else self.robot.check_q(q, "q")
        self.planner = DEFAULT_PLANNER if planner is None else planner
        self._trajectory = trajectory
        self._start(target)
        if q0 is not None and self._identifier is None:
            self._plan_from(q0)

    @classmethod
    def from_config(
        cls,
        controller: QPController,
        start: object,
        options: ColdStartConfig,
        *,
        trajectory: TaskTrajectory | None = None,
        gain: float = 50.0,
        ramp_time: float = 0.5,
        q: object | None = None,
        actuator_lag: object | None = None,
    ) -> ColdStart:
        """A :class:`ColdStart` with the motion fields of a ``[cold_start]`` table
        (``actuator_lag`` [s]: the table's, resolved against the plant by the caller)."""
        return cls(
            controller,
            start,
            trajectory=trajectory,
            gain=gain,
            tolerance=options.tolerance,
            damping=options.damping,
            nullspace_gain=options.nullspace_gain,
            speed_fraction=options.speed_fraction,
            time_cap=options.time_cap,
            handover=options.handover,
            blend_time=options.blend_time,
            ramp_time=ramp_time,
            q=q,
            actuator_lag=actuator_lag,
            reference_lag=options.reference_lag,
        )

    # ----------------------------------------------------------------- state
    def _start(self, target: np.ndarray) -> None:
        """Reset to a new move towards ``target`` (planned at the next cycle at rest)."""
        self.target = target
        self._hold = HoldReference(target)
        self._line: LineMove | None = None
        self._planning: Planning[LineMove] | None = None
        self._t_track = 0.0
        self._phase = MotionPhase.COLD_START
        self._status = MotionStatus.WORKING
        self._cycle_kinematics: tuple[np.ndarray, Any] | None = None
        self._plan_v: np.ndarray | None = None  # the plan's QP velocity of the last move cycle
        self._plan_a: np.ndarray | None = None  # and its acceleration [rad/s, rad/s²]
        if self.actuator is not None:
            self.actuator.reset()

    @property
    def phase(self) -> MotionPhase:
        """The phase of the next cycle."""
        return self._phase

    @property
    def status(self) -> MotionStatus:
        """The move's status so far."""
        return self._status

    @property
    def plan(self) -> PlannedPath | None:
        """The current plan (None until planned)."""
        return None if self._line is None else self._line.plan

    @property
    def duration(self) -> float | None:
        """Planned duration of the move [s] (None until planned; the joint move's if used)."""
        return None if self._line is None else self._line.duration

    @property
    def progress(self) -> float:
        """``τ / T`` of the move [1]."""
        if self._phase is not MotionPhase.COLD_START:
            return 1.0
        return 0.0 if self._line is None else self._line.progress

    @property
    def elapsed(self) -> float:
        """Time of the move so far [s] (commands issued times ``dt``)."""
        return 0.0 if self._line is None else self._line.steps * self.dt

    @property
    def q_home(self) -> np.ndarray | None:
        """Joint position the current move was planned from [rad]."""
        return None if self._line is None else self._line.q_home

    def info(self) -> dict[str, Any]:
        """Planning facts of the current move (for reports)."""
        return {} if self._line is None else {**self._line.info(), **self._plan_stats}

    # --------------------------------------------------------------- commands
    def retarget(self, new_start: object, *, trajectory: TaskTrajectory | None = None) -> None:
        """Move to ``new_start`` (3,) [m] from the current, possibly moving state.

        The next cycles brake inside the box (module doc) until the box holds rest, then the
        new line is planned from there. ``trajectory`` replaces the one to track after it
        (default: keep it; without one, hold ``new_start``).
        """
        target = check_point("new_start", new_start)
        check_trajectory(trajectory)
        if trajectory is not None:
            self._trajectory = trajectory
        self._start(target)

    def stop(self) -> None:
        """Brake to rest inside the box from the next cycle on (phase ``STOPPING``)."""
        self._phase = MotionPhase.STOPPING
        self._status = MotionStatus.BRAKING

    def step(
        self,
        q: object,
        v_prev: object,
        x_measured: object | None = None,
        a_prev: object | None = None,
        *,
        q_measured: object | None = None,
    ) -> MotionStep:
        """One control cycle from the current state.

        Parameters
        ----------
        q : (n,) array
            Joint position the command integrates from [rad].
        v_prev : (n,) array
            Previous command [rad/s].
        x_measured : (3,) array, optional
            Task-space estimate ``x̂`` [m]; default the model's ``x(q)``.
        a_prev : (n,) array, optional
            Previous acceleration [rad/s²] (for the jerk bound).
        q_measured : (n,) array, optional
            Measured joint positions [rad]: needed while ``actuator_lag="identify"``
            identifies the lag (:mod:`qpik.motion.identify_phase`), unused otherwise.

        Returns
        -------
        MotionStep
        """
        self._t0 = time.perf_counter()
        n = self._n
        q = check_vector("q", q, n)
        v_prev = check_vector("v_prev", v_prev, n)
        a_prev = None if a_prev is None else check_vector("a_prev", a_prev, n)
        x_hat = self._measured(q, x_measured)
        out: MotionStep | None
        if self._phase is MotionPhase.STOPPING:
            out = self._brake(q, v_prev, a_prev, x_hat, stopping=True)
        elif self._identifier is not None:
            q_m = None if q_measured is None else check_vector("q_measured", q_measured, n)
            out = self._identify(q, v_prev, a_prev, x_hat, q_m)
        elif self._phase is MotionPhase.COLD_START:
            out = self._move(q, v_prev, a_prev, x_hat)
        else:
            out = None
        if out is None:
            out = self._track(q, v_prev, a_prev, x_hat)
        return out
