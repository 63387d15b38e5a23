r"""The bounded cold start and the handover as an online controller (DESIGN.md §6, §12).

:class:`ColdStart` is called once per control cycle from the user's own loop, with the current
state, like a trajectory generator's ``update()``: it owns no plant, no loop and no log. Each
cycle of the move (phase :attr:`MotionPhase.COLD_START`):

1. read the state ``(q, v_prev[, a_prev], x̂)``; ``x̂ = x(q)`` when no measurement is given;
2. sample the plan at the path clock ``τ``: ``x_d(τ), ẋ_d(τ)``;
3. solve the QP with the feedback ``u = K (x_d − x̂) − d`` (``d`` the second-order drift of a
   step, :meth:`ColdStart._drift`), the *scalable* feed-forward
   ``u_s = (x_d(τ + dt) − x_d(τ)) / dt ≈ ẋ_d`` (the reference's chord over the step) and the
   null-space term (:meth:`ColdStart._secondary`): the QP's scale ``s ∈ [0, 1]`` slows the
   path down along the line instead of leaving it when the joint box saturates;
4. advance ``τ ← min(τ + s̃ dt, T)``.

The second-order drift is ``d = (x(q + v_prev dt) − x(q) − J v_prev dt) / dt``; the null space
follows the planned joint path, ``z = f (q̇_p + K_p (q_p − q)) + k ρ ∇w``.

No stall: the clock follows the scale ``s̃ = s`` only while the feed-forward matters
(and always on a step whose QP failed, whose substitute applies no feed-forward),
``‖ẋ_d‖ > v_free = 0.1 K ε`` [m/s]. Below it, pure feedback follows the reference within
``‖ẋ_d‖ / K ≤ 0.1 ε`` (the lag of a first-order loop tracking a ramp), so the clock runs at
``s̃ = 1`` whatever the scale: a scale that collapses where the reference barely moves (the
QP's penalty ``μ‖u_s‖²(1 − s)²`` vanishes with ``u_s``, so ``s`` is free there, ~1e-6 on 7-joint
arms near the end of the move) cannot hold the clock. Once ``τ = T`` the feed-forward is off
(``u_s = 0``) and the feedback closes the remaining error; the move ends
:attr:`MotionStatus.CONVERGED` on the first cycle with ``τ = T`` and ``‖x_start − x̂‖ < ε``.

Time cap: the move issues at most ``⌈cap / dt⌉`` commands, ``cap = min(time_cap, 3 T + 1 s)``
(the joint-space fallback: ``cap = time_cap``), so its duration is at most ``time_cap + dt``;
then tracking takes over from wherever the arm is (:attr:`MotionStatus.TIME_CAPPED`).

Infeasible line (the planner's ``feasible`` is False): a rest-to-rest minimum-jerk joint-space
move to an in-limit IK solution of ``x_start``, ``v = q̇_d + K (q_d − q)`` clipped into the box
(:attr:`MotionStatus.LINE_INFEASIBLE`); the end effector leaves the line.

Handover (phase :attr:`MotionPhase.HANDOVER`, then :attr:`MotionPhase.TRACKING`): tracking
starts in the cycle the move ends, from the current state, with
``u = ẋ_r + K (x_r − x̂)`` on the trajectory with its clock ramped in from rest
(``x_r(t) = x(σ(t))``, :func:`~qpik.trajectory.ramp_clock`, ``ramp_time``). ``λ`` and ``k``
move from their cold-start values to the controller's own over ``blend_time``: smoothly
(``"smooth"``, smoothstep; the null-space envelope falls to zero at the end of the move) or
linearly (``"linear"``, the paper's interpolation from the cold-start ``k``). The phase is
``HANDOVER`` while the clock ramps in or ``λ, k`` blend. Every command is the QP's, inside the
joint box at ``(q, v_prev, a_prev)``: the velocity is continuous, ``|Δv| ≤ a_max dt``.

:meth:`ColdStart.retarget` and a first call from a moving state brake first (``v = β v_prev``,
the smallest ``β ∈ [0, 1]`` inside the box: the joint-space direction is kept, so the end
effector stays on its current path), then plan from where the arm is as soon as the box holds
rest. :meth:`ColdStart.stop` brakes the same way to rest (phase :attr:`MotionPhase.STOPPING`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import check_scalar, check_vector
from ..controller import StepStatus
from ..errors import InvalidInputError
from ..trajectory import ramp_clock
from .line import (
    ENVELOPE_SHARE,
    LINE_MARGIN,
    JointMove,
    in_limit_ik,
    nullspace_envelope,
    plan_joint_move,
    smoothstep,
)
from .reference import (
    HoldReference,
    LinePlanner,
    PlannedPath,
    PositionReference,
    TaskReference,
    TaskTrajectory,
    plan_line_path,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..controller import StepResult
    from ..sim.scenario import ColdStartConfig

#: the planner of the straight move (the one place to swap the timing method)
DEFAULT_PLANNER: LinePlanner = plan_line_path
#: the move is cut at ``min(time_cap, CAP_FACTOR T + CAP_SLACK)`` [1], [s]
CAP_FACTOR, CAP_SLACK = 3.0, 1.0
#: the clock ignores the scale below a feed-forward of ``FREE_CLOCK_SHARE K ε`` [1]
FREE_CLOCK_SHARE = 0.1


class MotionPhase(Enum):
    """What the controller is doing this cycle."""

    COLD_START = "cold_start"  #: moving to the trajectory's start
    HANDOVER = "handover"  #: tracking, while the trajectory clock ramps in and λ, k blend
    TRACKING = "tracking"  #: tracking the trajectory at its nominal clock
    STOPPING = "stopping"  #: braking to rest after :meth:`ColdStart.stop`


class MotionStatus(Enum):
    """How the move is going or how it ended (none is an error)."""

    WORKING = "working"  #: the move is under way (or braking before it is planned)
    CONVERGED = "converged"  #: the path is done and ``‖x_start − x̂‖ < ε``
    TIME_CAPPED = "time_capped"  #: the move hit its time cap; tracking took over
    #: the line cannot be held; a bounded joint-space move was executed instead
    LINE_INFEASIBLE = "line_infeasible"
    BRAKING = "braking"  #: :meth:`ColdStart.stop` was called; braking
    STOPPED = "stopped"  #: at rest after :meth:`ColdStart.stop`


class CommandKind(Enum):
    """What produced a cycle's command."""

    QP = "qp"  #: the QP (move along the line, or tracking)
    JOINT_MOVE = "joint_move"  #: the joint-space fallback of an infeasible line
    BRAKE = "brake"  #: braking before a new plan, or after :meth:`ColdStart.stop`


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
        The QP's result (None unless ``kind`` is ``QP``).
    solve_time : float
        Wall time of this cycle [s].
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


def brake_command(v_prev: np.ndarray, box: Any) -> np.ndarray:
    r"""``v = β v_prev`` with the smallest ``β ∈ [0, 1]`` inside ``box``, else ``box.clip(0)``.

    Joint ``i`` needs ``lo_i ≤ β v_i ≤ hi_i``: ``β ∈ [lo_i/v_i, hi_i/v_i]`` (swapped for
    ``v_i < 0``), any ``β`` when ``v_i = 0`` and ``lo_i ≤ 0 ≤ hi_i``. Keeping the direction keeps
    the joint-space path, so the end effector decelerates along its current path.
    """
    lo, hi = box.lo, box.hi
    moving = v_prev != 0.0
    if np.any(~moving & ((lo > 0.0) | (hi < 0.0))):
        return box.clip(np.zeros_like(v_prev))
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = lo[moving] / v_prev[moving], hi[moving] / v_prev[moving]
    beta_lo = max(0.0, float(np.max(np.minimum(a, b)))) if a.size else 0.0
    beta_hi = min(1.0, float(np.min(np.maximum(a, b)))) if a.size else 1.0
    if beta_lo > beta_hi:
        return box.clip(np.zeros_like(v_prev))
    return box.clip(beta_lo * v_prev)


def _vector(name: str, value: object, n: int) -> np.ndarray:
    """``value`` as a finite (n,) float array (the per-cycle fast path of ``check_vector``)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape == (n,) and math.isfinite(float(np.add.reduce(arr))):
        return arr
    return check_vector(name, value, n)  # raises with the field, the value and the shape


def _fell_back(res: StepResult) -> bool:
    """True when the QP failed and the closed-form substitute (no feed-forward) was used."""
    return res.status is StepStatus.FALLBACK


class ColdStart:
    """Online cold start, handover and tracking (module doc).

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
        ``η``: share of the joint limits the plan uses [1], in ``(0, 1]``.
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
        The current joint position [rad], to plan at construction (else at the first step;
        planning takes a few hundred ms with :func:`~qpik.motion.reference.plan_line_path`, so
        a real-time loop plans before it starts). The time cap counts from the plan.
    planner : callable, optional
        ``planner(robot, q, x_target, *, limits, speed_fraction, min_duration) -> PlannedPath``
        (default :data:`DEFAULT_PLANNER`).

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

    def __new__(cls, controller: Any, start: object, **options: Any) -> ColdStart:
        """A (4, 4) ``start`` makes a :class:`~qpik.motion.pose_motion.PoseColdStart`."""
        if cls is ColdStart and np.shape(start) == (4, 4):
            from .pose_motion import PoseColdStart

            return super().__new__(PoseColdStart)
        return super().__new__(cls)

    def __init__(
        self,
        controller: Any,
        start: object,
        *,
        trajectory: TaskTrajectory | None = None,
        gain: float = 50.0,
        tolerance: float = 1e-4,
        damping: float = 1e-3,
        nullspace_gain: float = 300.0,
        speed_fraction: float = 0.8,
        time_cap: float = 10.0,
        handover: str = "smooth",
        blend_time: float = 0.05,
        ramp_time: float = 0.5,
        posture_gain: float = 10.0,
        q: object | None = None,
        planner: LinePlanner | None = None,
    ) -> None:
        self.controller = controller
        self.robot = controller.robot
        self._n = int(self.robot.n)
        self.dt = float(controller.config.dt)
        self.limits = controller.limits
        self.task: TaskReference = PositionReference(self.robot)
        target = check_vector("start", start, self.task.dim)
        if trajectory is not None and not callable(getattr(trajectory, "sample", None)):
            raise InvalidInputError(
                f"trajectory must have a sample(t) method, got {type(trajectory).__name__}"
            )
        self.gain = check_scalar("gain", gain, low=0.0)
        self.tolerance = check_scalar("tolerance", tolerance, low=0.0, low_open=True)
        self.damping = check_scalar("damping", damping, low=0.0)
        self.nullspace_gain = check_scalar("nullspace_gain", nullspace_gain, low=0.0)
        self.speed_fraction = check_scalar(
            "speed_fraction", speed_fraction, low=0.0, high=1.0, low_open=True
        )
        self.time_cap = check_scalar("time_cap", time_cap, low=0.0, low_open=True)
        if handover not in ("smooth", "linear"):
            raise InvalidInputError(f"handover must be 'smooth' or 'linear', got {handover!r}")
        self.handover = handover
        self.blend_time = check_scalar("blend_time", blend_time, low=0.0)
        self.ramp_time = check_scalar("ramp_time", ramp_time, low=0.0)
        self.posture_gain = check_scalar("posture_gain", posture_gain, low=0.0)
        self._t0 = 0.0  # wall clock at the start of the current cycle [s]
        q0 = None if q is None else self.robot.check_q(q, "q")
        self.planner = DEFAULT_PLANNER if planner is None else planner
        self._trajectory = trajectory
        self._start(target)
        if q0 is not None:
            self._plan_from(q0)

    @classmethod
    def from_config(
        cls,
        controller: Any,
        start: object,
        options: ColdStartConfig,
        *,
        trajectory: TaskTrajectory | None = None,
        gain: float = 50.0,
        ramp_time: float = 0.5,
        q: object | None = None,
    ) -> ColdStart:
        """A :class:`ColdStart` with the motion fields of a ``[cold_start]`` table."""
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
        )

    # ----------------------------------------------------------------- state
    def _start(self, target: np.ndarray) -> None:
        """Reset to a new move towards ``target`` (planned at the next cycle at rest)."""
        self.target = target
        self._hold = HoldReference(target)
        self._plan: PlannedPath | None = None
        self._samples: dict[float, np.ndarray] = {}
        self._fallback: JointMove | None = None
        self._tau = 0.0
        self._steps = 0  # commands issued by the move
        self._cap_steps = 0
        self._t_track = 0.0
        self._phase = MotionPhase.COLD_START
        self._status = MotionStatus.WORKING
        self._q_home: np.ndarray | None = None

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
        return self._plan

    @property
    def duration(self) -> float | None:
        """Planned duration of the move [s] (None until planned; the joint move's if used)."""
        if self._plan is None:
            return None
        return self._fallback.duration if self._fallback is not None else self._plan.duration

    @property
    def progress(self) -> float:
        """``τ / T`` of the move [1]."""
        if self._phase is not MotionPhase.COLD_START:
            return 1.0
        T = self.duration
        if T is None:
            return 0.0
        tau = self._steps * self.dt if self._fallback is not None else self._tau
        return min(tau / T, 1.0)

    @property
    def elapsed(self) -> float:
        """Time of the move so far [s] (commands issued times ``dt``)."""
        return self._steps * self.dt

    @property
    def q_home(self) -> np.ndarray | None:
        """Joint position the current move was planned from [rad]."""
        return self._q_home

    def info(self) -> dict[str, Any]:
        """Planning facts of the current move (for reports)."""
        plan = self._plan
        if plan is None:
            return {}
        T = plan.duration
        return {
            **plan.facts,
            "segment_duration": T,
            "path_progress": self._tau / T if T > 0 else 1.0,
            "planned_duration_exceeds_cap": T > self.time_cap,
            "line_feasible": plan.feasible,
            "line_infeasible_reason": plan.reason,
            "fallback": "joint_space_min_jerk" if self._fallback is not None else "",
        }

    # --------------------------------------------------------------- commands
    def retarget(self, new_start: object, *, trajectory: TaskTrajectory | None = None) -> None:
        """Move to ``new_start`` (3,) [m] from the current, possibly moving state.

        The next cycles brake inside the box (module doc) until the box holds rest, then the
        new line is planned from there. ``trajectory`` replaces the one to track after it
        (default: keep it; without one, hold ``new_start``).
        """
        target = check_vector("new_start", new_start, self.task.dim)
        if trajectory is not None:
            if not callable(getattr(trajectory, "sample", None)):
                raise InvalidInputError(
                    f"trajectory must have a sample(t) method, got {type(trajectory).__name__}"
                )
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

        Returns
        -------
        MotionStep
        """
        self._t0 = time.perf_counter()
        n = self._n
        q = _vector("q", q, n)
        v_prev = _vector("v_prev", v_prev, n)
        a_prev = None if a_prev is None else _vector("a_prev", a_prev, n)
        if x_measured is None:
            x_hat = self.task.measure(q)
        else:
            x_hat = _vector("x_measured", x_measured, self.task.dim)
        if self._phase is MotionPhase.STOPPING:
            out = self._brake(q, v_prev, a_prev, x_hat, stopping=True)
        elif self._phase is MotionPhase.COLD_START:
            out = self._move(q, v_prev, a_prev, x_hat)
        else:
            out = None
        if out is None:
            out = self._track(q, v_prev, a_prev, x_hat)
        return out

    # -------------------------------------------------------------- internals
    def _result(
        self,
        v: np.ndarray,
        reference: np.ndarray,
        x_hat: np.ndarray,
        *,
        target: np.ndarray | None = None,
        scale: float = 1.0,
        kind: CommandKind = CommandKind.QP,
        step: StepResult | None = None,
    ) -> MotionStep:
        target = self.target if target is None else target
        T = self.duration
        e = self.task.error(target, x_hat)
        return MotionStep(
            v=v,
            phase=self._phase,
            status=self._status,
            progress=self.progress,
            duration=0.0 if T is None else T,
            scale=scale,
            reference=reference,
            target=target,
            error=math.sqrt(float(e @ e)),
            kind=kind,
            step=step,
            solve_time=time.perf_counter() - self._t0,
        )

    def _brake(
        self,
        q: np.ndarray,
        v_prev: np.ndarray,
        a_prev: np.ndarray | None,
        x_hat: np.ndarray,
        *,
        stopping: bool,
    ) -> MotionStep:
        box = self.controller.box(q, v_prev, a_prev)
        v = brake_command(v_prev, box)
        if stopping and not np.any(v) and not np.any(v_prev):
            self._status = MotionStatus.STOPPED
        target = x_hat if stopping else self.target
        return self._result(v, x_hat, x_hat, target=target, kind=CommandKind.BRAKE)

    def _plan_from(self, q: np.ndarray) -> None:
        self._q_home = q.copy()
        plan = self.planner(
            self.robot,
            q,
            self.target,
            limits=self.limits,
            speed_fraction=self.speed_fraction,
            min_duration=self.dt,
        )
        self._plan = plan
        if plan.feasible:
            cap = min(self.time_cap, CAP_FACTOR * plan.duration + CAP_SLACK)
        else:
            q1, _ = in_limit_ik(
                self.robot, self.target, q, limits=self.limits, seeds=[plan.q_end],
                margin=LINE_MARGIN,
            )  # fmt: skip
            self._fallback = plan_joint_move(
                q, q1, self.limits, speed_fraction=self.speed_fraction, min_duration=self.dt
            )
            cap = min(self.time_cap, self._fallback.duration)
        self._cap_steps = max(1, math.ceil(cap / self.dt - 1e-9))

    def _move(
        self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None, x_hat: np.ndarray
    ) -> MotionStep | None:
        """A cycle of the move, or None when it ends now (tracking takes this cycle)."""
        if self._plan is None:
            box = self.controller.box(q, v_prev, a_prev)
            if np.any(box.lo > 0.0) or np.any(box.hi < 0.0):
                return self._brake(q, v_prev, a_prev, x_hat, stopping=False)
            self._plan_from(q)
        if self._steps >= self._cap_steps:
            if self._fallback is not None and self._fallback.duration <= self.time_cap:
                self._status = MotionStatus.LINE_INFEASIBLE
            else:
                self._status = MotionStatus.TIME_CAPPED
            return self._end_move()
        if self._fallback is not None:
            return self._joint_move(q, v_prev, a_prev, x_hat)
        plan = self._plan
        assert plan is not None
        T = plan.duration
        err = self.task.error(self.target, x_hat)
        if self._tau >= T and float(np.linalg.norm(err)) < self.tolerance:
            self._status = MotionStatus.CONVERGED
            return self._end_move()
        x_d = self._sample(self._tau)
        k = self.nullspace_gain * nullspace_envelope(self._tau / T, self.handover == "smooth")
        if k > 0.0:
            x_m, jac, _, grad = self.robot.kinematics(q)
        else:
            (x_m, jac), grad = self.robot.position_and_jacobian(q), None
        u = self.gain * self.task.error(x_d, x_hat) - self._drift(q, v_prev, x_m, jac)
        # the reference's chord over this step, not ẋ_d(τ): no O(ẍ_d dt / K) lead on the path
        ff = (self._sample(min(self._tau + self.dt, T)) - x_d) / self.dt
        ff_norm = float(np.linalg.norm(ff))
        scaled = self._tau < T and ff_norm > 1e-12
        res = self.task.solve(
            self.controller,
            q,
            v_prev,
            u,
            u_scalable=ff if scaled else None,
            a_prev=a_prev,
            damping=self.damping,
            nullspace_gain=k,
            z=self._secondary(q, k, grad),
        )
        scale = float(res.scale) if scaled else 1.0
        free = ff_norm <= FREE_CLOCK_SHARE * self.gain * self.tolerance and not _fell_back(res)
        clock = 1.0 if free else scale
        out = self._result(res.v, x_d, x_hat, scale=scale, step=res)
        self._tau = min(self._tau + clock * self.dt, T)
        self._steps += 1
        return out

    def _sample(self, tau: float) -> np.ndarray:
        """``x_d(τ)`` [m] of the plan (the last two samples are kept: a step at full clock
        rate asks for the previous step's ``τ + dt`` again)."""
        cache = self._samples
        if tau in cache:
            return cache[tau]
        assert self._plan is not None
        x = np.asarray(self._plan.timing.sample(tau).position, dtype=float)
        self._samples = {k: cache[k] for k in list(cache)[-1:]} | {tau: x}
        return x

    def _drift(
        self, q: np.ndarray, v_prev: np.ndarray, x: np.ndarray, jac: np.ndarray
    ) -> np.ndarray:
        r"""Second-order drift of one step at ``v_prev`` [m/s] (zero for a linear map).

        .. math:: d = \big(x(q + v_{prev} dt) - x(q) - J(q) v_{prev} dt\big) / dt
                  \approx \tfrac12 v_{prev}^T H v_{prev} dt

        ``J v`` predicts the step to first order; subtracting ``d`` from ``u`` keeps the
        executed chord of a fast move on the line instead of offsetting it by ``≈ d / K``.
        ``x, jac``: the model's ``x(q)`` [m] and ``J(q)`` [m/rad].
        """
        if not np.any(v_prev):
            return np.zeros(self.task.dim)
        step = v_prev * self.dt
        return (self.task.measure(q + step) - x - jac @ step) / self.dt

    def _secondary(self, q: np.ndarray, k: float, grad: np.ndarray | None) -> np.ndarray | None:
        """``z = f(τ/T) (q̇_p(τ) + K_p (q_p(τ) − q)) + k ∇w(q)`` (None: the controller's).

        ``grad``: ``∇w(q)`` [m³/rad] when ``k > 0``.

        ``f`` falls from 1 to 0 over the last 20 % of the path (smoothstep), so the pull towards
        the planned joint path is gone at the handover, where tracking's ``z`` takes over.
        """
        plan = self._plan
        if plan is None or plan.joint_reference is None or self.posture_gain == 0.0:
            return None
        T = plan.duration
        fall = smoothstep((1.0 - self._tau / T) / ENVELOPE_SHARE) if T > 0.0 else 0.0
        if fall == 0.0 and k == 0.0:
            return None
        q_p, dq_p = plan.joint_reference(self._tau)
        z = fall * (dq_p + self.posture_gain * (q_p - q))
        if grad is not None:
            z = z + k * grad
        return z

    def _joint_move(
        self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None, x_hat: np.ndarray
    ) -> MotionStep:
        move = self._fallback
        assert move is not None
        t = self._steps * self.dt
        q_d, _ = move.sample(t)
        q_next, _ = move.sample(t + self.dt)
        v = (q_next - q_d) / self.dt + self.gain * (q_d - q)
        v = self.controller.box(q, v_prev, a_prev).clip(v)
        out = self._result(v, self.task.measure(q_next), x_hat, kind=CommandKind.JOINT_MOVE)
        self._steps += 1
        return out

    def _end_move(self) -> None:
        self._phase = MotionPhase.HANDOVER
        self._t_track = 0.0
        return None

    def _tracking_reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(x_r, ẋ_r)`` of the trajectory on the ramped clock at ``t`` [s] after the handover."""
        traj = self._trajectory if self._trajectory is not None else self._hold
        sig, dsig, _ = ramp_clock(t, self.ramp_time)
        ref = traj.sample(sig)
        return np.asarray(ref.position, dtype=float), np.asarray(ref.velocity, dtype=float) * dsig

    def _blend(self, t: float) -> tuple[float | None, float | None]:
        """``(λ, k)`` at ``t`` [s] after the handover (None: the controller's own)."""
        T = self.blend_time
        if t >= T or T <= 0.0:
            return None, None
        cfg = self.controller.config
        lam0 = self.damping
        k0 = self.nullspace_gain if self.handover == "linear" else 0.0
        u = t / T
        h = smoothstep(u) if self.handover == "smooth" else min(max(u, 0.0), 1.0)
        return lam0 + (cfg.damping - lam0) * h, k0 + (cfg.nullspace_gain - k0) * h

    def _track(
        self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None, x_hat: np.ndarray
    ) -> MotionStep:
        t = self._t_track
        x_r, v_r = self._tracking_reference(t)
        u = v_r + self.gain * self.task.error(x_r, x_hat)
        lam, k = self._blend(t)
        res = self.controller.step(q, v_prev, u, a_prev=a_prev, damping=lam, nullspace_gain=k)
        ramping = t < max(self.blend_time, self.ramp_time)
        self._phase = MotionPhase.HANDOVER if ramping else MotionPhase.TRACKING
        out = self._result(res.v, x_r, x_hat, target=x_r, scale=float(res.scale), step=res)
        self._t_track = t + self.dt
        return out
