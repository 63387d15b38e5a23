r"""The plan of one move and its clocks (``docs/design.md`` §6, §12).

:class:`LineMove` holds what :class:`~qpik.motion.online.ColdStart` planned from the state it
started the move in: the planner's :class:`~qpik.motion.reference.PlannedPath`, the path clock
``τ ∈ [0, T]`` and the count of commands issued.

No stall: the clock (:meth:`LineMove.clock`) follows the scale ``s̃ = s`` only while the
feed-forward matters, ``‖ẋ_d‖ > v_free = 0.1 K ε`` [m/s] (and always on a step whose QP failed,
whose substitute applies no feed-forward). Below it, pure feedback follows the reference within
``‖ẋ_d‖ / K ≤ 0.1 ε`` (the lag of a first-order loop tracking a ramp), so the clock runs at
``s̃ = 1`` whatever the scale: a scale that collapses where the reference barely moves (the
QP's penalty ``μ‖u_s‖²(1 − s)²`` vanishes with ``u_s``, so ``s`` is free there, ~1e-6 on 7-joint
arms near the end of the move) cannot hold the clock. Once ``τ = T`` the feed-forward is off
(``u_s = 0``) and the feedback closes the remaining error; the move ends
``MotionStatus.CONVERGED`` on the first cycle with ``τ = T`` and ``‖x_start − x̂‖ < ε``.

Time cap: the move issues at most ``⌈cap / dt⌉`` commands, ``cap = min(time_cap, 3 T + 1 s)``
(the joint-space fallback: ``cap = time_cap``), so its duration is at most ``time_cap + dt``;
then tracking takes over from wherever the arm is (``MotionStatus.TIME_CAPPED``).

Infeasible line (the planner's ``feasible`` is False): a rest-to-rest minimum-jerk joint-space
move to an in-limit IK solution of ``x_start`` (:func:`~qpik.motion.line.plan_joint_move`),
``v = q̇_d + K (q_d − q)`` clipped into the box (``MotionStatus.LINE_INFEASIBLE``); the end
effector leaves the line.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .line import LINE_MARGIN, JointMove, in_limit_ik, in_limit_ik_steps, plan_joint_move
from .planner import INCREMENTAL, LineTiming
from .planning import GRID_STAGE, PlanSteps, drain
from .reference import LinePlanner, PlannedPath
from .step import MotionStatus

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot

#: the clock ignores the scale below a feed-forward of ``FREE_CLOCK_SHARE K ε`` [1]
FREE_CLOCK_SHARE = 0.1
#: the move is cut at ``min(time_cap, CAP_FACTOR T + CAP_SLACK)`` [1], [s]
CAP_FACTOR, CAP_SLACK = 3.0, 1.0


@dataclass
class LineMove:
    """One planned move: its plan, the fallback if the line is infeasible, and its clocks.

    Attributes
    ----------
    plan : PlannedPath
    q_home : (n,) array
        Joint position the move was planned from [rad].
    dt : float
        Control period [s].
    time_cap : float
        The controller's cap on the move [s].
    fallback : JointMove or None
        The joint-space move that runs when the line is infeasible.
    cap_steps : int
        Most commands the move issues (module doc).
    tau : float
        Path clock ``τ`` [s].
    steps : int
        Commands issued so far.
    """

    plan: PlannedPath
    q_home: np.ndarray
    dt: float
    time_cap: float
    fallback: JointMove | None
    cap_steps: int
    tau: float = 0.0
    steps: int = 0
    _samples: dict[float, np.ndarray] = field(default_factory=dict, repr=False)

    @classmethod
    def plan_from(
        cls, planner: LinePlanner, robot: Any, q: np.ndarray, target: np.ndarray, **kw: Any
    ) -> LineMove:
        """Plan the move ``x(q) → target`` in one call (:meth:`plan_steps` run to its end)."""
        return drain(cls.plan_steps(planner, robot, q, target, **kw))

    @classmethod
    def plan_steps(
        cls,
        planner: LinePlanner,
        robot: Robot,
        q: np.ndarray,
        target: np.ndarray,
        *,
        limits: Any,
        speed_fraction: float,
        dt: float,
        time_cap: float,
        found: Callable[[PlannedPath], None] | None = None,
    ) -> PlanSteps[LineMove]:
        """Plan the move ``x(q) → target`` (the fallback too when the line is infeasible) in
        pieces of bounded work (:mod:`qpik.motion.planning`).

        A planner with an incremental form (:data:`~qpik.motion.planner.INCREMENTAL`, as
        :func:`~qpik.motion.planner.time_optimal_line`, or its ``steps`` attribute, as
        :data:`~qpik.motion.fastest.fastest_line`) is run piece by piece; any other planner
        is one piece. ``found(plan)`` is called as soon as the line's plan is known, before the
        fallback's IK (an infeasible line is reported from then on).
        """
        options = dict(limits=limits, speed_fraction=speed_fraction, min_duration=dt)
        steps = INCREMENTAL.get(planner) or getattr(planner, "steps", None)
        if steps is not None:
            plan = yield from steps(robot, q, target, **options)
        else:
            yield GRID_STAGE
            plan = planner(robot, q, target, **options)
        if found is not None:
            found(plan)
        fallback = None
        if plan.feasible:
            cap = min(time_cap, CAP_FACTOR * plan.duration + CAP_SLACK)
        else:
            q1 = yield from cls.fallback_joints_steps(
                robot, target, q, limits=limits, seed=plan.q_end
            )
            fallback = plan_joint_move(
                q, q1, limits, speed_fraction=speed_fraction, min_duration=dt
            )
            cap = min(time_cap, fallback.duration)
        steps_cap = max(1, math.ceil(cap / dt - 1e-9))
        return cls(plan, q.copy(), dt, time_cap, fallback, steps_cap)

    @classmethod
    def fallback_joints_steps(
        cls, robot: Any, target: np.ndarray, q: np.ndarray, *, limits: Any, seed: np.ndarray
    ) -> PlanSteps[np.ndarray]:
        """:meth:`fallback_joints` in pieces: :func:`~qpik.motion.line.in_limit_ik_steps` for
        this class; a subclass that overrides only :meth:`fallback_joints` runs it as one piece.
        """
        if cls.fallback_joints is not LineMove.fallback_joints:
            yield GRID_STAGE
            return cls.fallback_joints(robot, target, q, limits=limits, seed=seed)
        q1, _ = yield from in_limit_ik_steps(
            robot, target, q, limits=limits, seeds=[seed], margin=LINE_MARGIN
        )
        return q1

    @staticmethod
    def fallback_joints(
        robot: Robot, target: np.ndarray, q: np.ndarray, *, limits: Any, seed: np.ndarray
    ) -> np.ndarray:
        """The fallback's goal: an IK solution of ``target`` inside the position limits
        (``LINE_MARGIN`` inside; :func:`~qpik.motion.line.in_limit_ik` from ``q`` and ``seed``)
        [rad]."""
        q1, _ = in_limit_ik(robot, target, q, limits=limits, seeds=[seed], margin=LINE_MARGIN)
        return q1

    def reference(self, tau: float) -> np.ndarray:
        """``x_d(τ)`` [m]: the position of the plan's sample."""
        return np.asarray(self.plan.timing.sample(tau).position, dtype=float)

    @property
    def duration(self) -> float:
        """Planned duration [s] (the joint move's when it runs)."""
        return self.fallback.duration if self.fallback is not None else self.plan.duration

    @property
    def progress(self) -> float:
        """``τ / T`` [1] (the joint move: elapsed over its duration)."""
        tau = self.steps * self.dt if self.fallback is not None else self.tau
        return min(tau / self.duration, 1.0)

    @property
    def capped(self) -> bool:
        """True once the move issued its :attr:`cap_steps` commands."""
        return self.steps >= self.cap_steps

    def end_status(self) -> MotionStatus:
        """The status of a move that ran out of commands (module doc)."""
        if self.fallback is not None and self.fallback.duration <= self.time_cap:
            return MotionStatus.LINE_INFEASIBLE
        return MotionStatus.TIME_CAPPED

    def sample(self, tau: float) -> np.ndarray:
        """:meth:`reference` at ``τ``, the last two samples kept (a step at full clock rate
        asks for the previous step's ``τ + dt`` again)."""
        cache = self._samples
        if tau in cache:
            return cache[tau]
        x = self.reference(tau)
        self._samples = {k: cache[k] for k in list(cache)[-1:]} | {tau: x}
        return x

    @staticmethod
    def clock(scale: float, feed_forward: float, gain_tolerance: float, fell_back: bool) -> float:
        """``s̃`` [1]: the QP's ``scale`` while the feed-forward ``‖ẋ_d‖`` [m/s] exceeds
        ``FREE_CLOCK_SHARE K ε`` (``gain_tolerance`` = ``K ε`` [m/s]) or the QP fell back, else 1
        (module doc)."""
        free = feed_forward <= FREE_CLOCK_SHARE * gain_tolerance and not fell_back
        return 1.0 if free else scale

    def line_state(self, x: np.ndarray) -> tuple[float, float] | None:
        """``(δ, λ)`` of the measured position ``x`` (3,) [m] on a straight position line: its
        distance ``δ`` [m] to the segment, at the measured progress ``s_m = clip((x − p_0)·d,
        0, L)``, and the lead ``λ = s(τ) − s_m`` [m] of the plan over it; None for any other
        plan (a pose line, a move of zero length)."""
        timing = self.plan.timing
        if not isinstance(timing, LineTiming) or timing.timing is None or np.shape(x) != (3,):
            return None
        d = timing.direction
        e = x - timing.p0
        s_m = min(max(float(e @ d), 0.0), float(timing.timing.length))
        lateral = e - s_m * d
        return math.sqrt(float(lateral @ lateral)), float(timing.arc(self.tau)[0]) - s_m

    def advance(self, clock: float) -> None:
        """One command issued; ``τ ← min(τ + clock dt, T)`` (``clock`` [1])."""
        self.tau = min(self.tau + clock * self.dt, self.plan.duration)
        self.steps += 1

    def info(self) -> dict[str, Any]:
        """Planning facts of the move (for reports)."""
        plan = self.plan
        T = plan.duration
        return {
            **plan.facts,
            "segment_duration": T,
            "path_progress": self.tau / T if T > 0 else 1.0,
            "planned_duration_exceeds_cap": T > self.time_cap,
            "line_feasible": plan.feasible,
            "line_infeasible_reason": plan.reason,
            "fallback": "joint_space_min_jerk" if self.fallback is not None else "",
        }
