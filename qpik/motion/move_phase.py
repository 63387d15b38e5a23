r"""The move phase of :class:`~qpik.motion.online.ColdStart`: one cycle along the planned line.

:class:`MovePhase`, a base of :class:`~qpik.motion.online.ColdStart` (and through it of
:class:`~qpik.motion.pose_motion.PoseColdStart`), runs steps 2–4 of the move cycle
(:mod:`qpik.motion.online`): sample the plan at the path clock, solve the QP with the feedback,
the scalable chord feed-forward and the null-space term, advance the clock by the QP's scale.
What differs between a position and a pose move is behind four hooks: :meth:`_within`,
:meth:`_move_terms`, :meth:`_feed_forward_size` and :meth:`_solve_extra`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..controller import ACTIVE_TOL, StepStatus
from .actuator import command_step
from .braking import brake_command
from .commands import joint_move_command, posture_term, step_drift
from .line import nullspace_envelope
from .move import LineMove
from .planning import Planning
from .step import CommandKind, MotionStatus, MotionStep

if TYPE_CHECKING:  # pragma: no cover
    from ..controller import QPController, StepResult
    from ..robots.limits import JointLimits
    from ..robots.protocol import Robot
    from .actuator import ActuatorLag
    from .reference import LinePlanner, PlannedPath, TaskReference


class MovePhase:
    """The cycles of the move (module doc); the state lives on the :class:`ColdStart`.

    The subclass sets the attributes below and provides ``_result``, ``_brake`` and
    ``_end_move``.
    """

    controller: QPController
    _plan_controller: QPController  # the plan's QP (the controller, or under plan_limits)
    robot: Robot
    limits: JointLimits
    plan_limits: JointLimits
    actuator: ActuatorLag | None
    _plan_v: np.ndarray | None
    _plan_a: np.ndarray | None
    task: TaskReference
    planner: LinePlanner
    move_type: type[LineMove]
    target: np.ndarray
    dt: float
    gain: float
    tolerance: float
    damping: float
    nullspace_gain: float
    speed_fraction: float
    time_cap: float
    handover: str
    posture_gain: float
    planning_budget: int
    planning_time: float | None
    path_tolerance: float | None
    max_lead: float | None
    _line: LineMove | None
    _planning: Planning[LineMove] | None
    _plan_stats: dict[str, Any]
    _status: MotionStatus
    _cycle_kinematics: tuple[np.ndarray, Any] | None
    # methods of the other bases (annotations only: a stub here would shadow them in the MRO)
    _brake: Callable[..., MotionStep]  # BrakingPhase
    _end_move: Callable[[], MotionStep | None]  # TrackingPhase

    def _result(self, *args: Any, **kwargs: Any) -> MotionStep:
        """The cycle's :class:`~qpik.motion.step.MotionStep` (the subclass's)."""
        raise NotImplementedError  # pragma: no cover

    def _plan_options(self) -> dict[str, Any]:
        return {
            "limits": self.plan_limits,
            "speed_fraction": self.speed_fraction,
            "dt": self.dt,
            "time_cap": self.time_cap,
        }

    def _plan_from(self, q: np.ndarray) -> None:
        """Plan the move from ``q`` in one call (at construction, before the loop)."""
        planning = Planning(
            self.move_type.plan_steps(
                self.planner, self.robot, q, self.target, **self._plan_options()
            ),
            budget=2**62,
            time_budget=None,
        )
        planning.advance()
        self._finish_plan(planning)

    def _finish_plan(self, planning: Planning[LineMove]) -> None:
        self._line = planning.result
        self._planning = None
        self._plan_stats = {
            "plan_time": planning.wall_time,
            "plan_cycles": planning.calls,
            "plan_work": planning.work,
        }

    def _found(self, plan: PlannedPath) -> None:
        """The line's plan is known (the fallback may still be planning)."""
        if not plan.feasible:
            self._status = MotionStatus.LINE_INFEASIBLE

    def _plan_cycle(
        self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None, x_hat: np.ndarray
    ) -> MotionStep | None:
        """A cycle before the move has its plan: brake to rest, then plan a bounded piece per
        cycle while holding rest (``MotionStatus.PLANNING``); None once the plan is there."""
        planning = self._planning
        if planning is None:
            box = self.controller.box(q, v_prev, a_prev)
            if np.any(box.lo > 0.0) or np.any(box.hi < 0.0):
                return self._brake(q, v_prev, a_prev, x_hat, stopping=False)
            self._status = MotionStatus.PLANNING
            planning = Planning(
                self.move_type.plan_steps(
                    self.planner,
                    self.robot,
                    q.copy(),
                    self.target,
                    found=self._found,
                    **self._plan_options(),
                ),
                budget=self.planning_budget,
                time_budget=self.planning_time,
            )
            self._planning = planning
        elapsed = planning.advance()
        if planning.done:
            self._finish_plan(planning)
            if self._status is MotionStatus.PLANNING:
                self._status = MotionStatus.WORKING
        return self._result(
            self._hold_command(q, v_prev, a_prev),
            x_hat,
            x_hat,
            kind=CommandKind.HOLD,
            plan_time=elapsed,
        )

    def _hold_command(
        self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None
    ) -> np.ndarray:
        """The command of a planning cycle: rest. At rest (``v_prev = 0``, ``a_prev = 0`` or
        None) inside the position limits, ``v = 0`` lies in every bound of the box (docs/design.md
        §5), so the box is not computed; otherwise the box's brake (:func:`brake_command`)."""
        lim = self.limits
        at_rest = not np.any(v_prev) and (a_prev is None or not np.any(a_prev))
        if at_rest and np.all(q >= lim.q_min) and np.all(q <= lim.q_max):
            return np.zeros_like(v_prev)
        return brake_command(v_prev, self.controller.box(q, v_prev, a_prev))

    def _move(
        self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None, x_hat: np.ndarray
    ) -> MotionStep | None:
        """A cycle of the move, or None when it ends now (tracking takes this cycle)."""
        if self._line is None:
            return self._plan_cycle(q, v_prev, a_prev, x_hat)
        line = self._line
        assert line is not None
        if line.capped:
            self._status = line.end_status()
            return self._end_move()
        if line.fallback is not None:
            return self._joint_move(line, q, v_prev, a_prev, x_hat)
        tau, T = line.tau, line.plan.duration
        if tau >= T and self._within(self.target, x_hat):
            self._status = MotionStatus.CONVERGED
            return self._end_move()
        x_d = line.sample(tau)
        lag = self.actuator
        k = self.nullspace_gain * nullspace_envelope(tau / T, self.handover == "smooth")
        # the reference's chord over this step, not ẋ_d(τ): no O(ẍ_d dt / K) lead on the path
        x_next = line.sample(min(tau + self.dt, T))
        if lag is None:
            u, ff, grad = self._move_terms(q, v_prev, x_hat, x_d, x_next, k)
        else:  # the feedback toward the lagged reference x^r, the same chord x_next − x_d
            lag.observe(v_prev)
            x_r = lag.reference(x_d)
            u, ff, grad = self._move_terms(q, v_prev, x_hat, x_r, x_r + (x_next - x_d), k)
        size, ratio, threshold = self._feed_forward_size(ff)
        scaled = tau < T and size > 1e-12
        z = posture_term(
            line.plan.joint_reference, tau, T, q, posture_gain=self.posture_gain, k=k, grad=grad
        )
        plan_v, plan_a = self._plan_state(v_prev, a_prev)
        res = self.task.solve(
            self._plan_controller,
            q,
            plan_v,
            u,
            u_scalable=ff if scaled else None,
            a_prev=plan_a,
            damping=self.damping,
            nullspace_gain=k,
            z=z,
            **self._solve_extra(x_d),
        )
        scale = float(res.scale) if scaled else 1.0
        if lag is None:
            out = self._result(res.v, x_d, x_hat, scale=scale, step=res)
        else:
            out = self._compensated_result(res, q, v_prev, a_prev, plan_v, x_d, x_hat, scale)
        fell_back = res.status is StepStatus.FALLBACK  # the substitute applies no feed-forward
        line.advance(line.clock(scale, ratio, threshold, fell_back) * self.path_gate(line, x_hat))
        if lag is not None:
            lag.advance_reference(x_d, line.sample(line.tau))
        return out

    def _plan_state(
        self, v_prev: np.ndarray, a_prev: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """``(v, a)`` the plan's QP starts from: the command's without an actuator model, else
        its own last output (the motion before the compensation; rest at the move's start)."""
        if self.actuator is None or self._plan_v is None:
            return v_prev, a_prev
        return self._plan_v, None if a_prev is None else self._plan_a

    def _compensated_result(
        self,
        res: StepResult,
        q: np.ndarray,
        v_prev: np.ndarray,
        a_prev: np.ndarray | None,
        plan_v: np.ndarray,
        reference: np.ndarray,
        x_hat: np.ndarray,
        scale: float,
        target: np.ndarray | None = None,
    ) -> MotionStep:
        """The cycle of the plan's result ``res``: its velocity through the lag's inverse
        (:meth:`~qpik.motion.actuator.ActuatorLag.command`), clipped into the box of the
        command's own state (the box stays the hard constraint); the step reported is the
        command's (:func:`~qpik.motion.actuator.command_step`), the plan's beside it."""
        assert self.actuator is not None
        v_plan = res.v
        self._plan_a = (v_plan - plan_v) / self.dt
        self._plan_v = v_plan.copy()
        command = self.actuator.command(v_plan)
        step = command_step(res, command, self.controller.box(q, v_prev, a_prev))
        return self._result(
            step.v,
            reference,
            x_hat,
            target=target,
            scale=scale,
            step=step,
            plan_step=res,
            clipped=bool(np.any(np.abs(step.v - command) > ACTIVE_TOL)),
        )

    def path_gate(self, line: LineMove, x_hat: np.ndarray) -> float:
        """Path following: the clock's share ``g ∈ [0, 1]`` from the measured state
        (:meth:`~qpik.motion.move.LineMove.line_state`). ``g = 1`` while the measured
        distance to the line ``δ ≤ δ_0`` (``path_tolerance``), falling linearly to 0 at
        ``2 δ_0`` (the clock holds and the feedback, toward the reference on the line, corrects
        the deviation first); 0 while the plan leads the measured progress by more than
        ``max_lead``. None of the two disables the gate."""
        tol, max_lead = self.path_tolerance, self.max_lead
        state = None if tol is None and max_lead is None else line.line_state(x_hat)
        if state is None:
            return 1.0
        deviation, lead = state
        if max_lead is not None and lead > max_lead:
            return 0.0
        return 1.0 if tol is None or deviation <= tol else max(0.0, 2.0 - deviation / tol)

    def _within(self, target: np.ndarray, x_hat: np.ndarray) -> bool:
        """Whether ``x̂`` is within the tolerance of ``target``."""
        return float(np.linalg.norm(self.task.error(target, x_hat))) < self.tolerance

    def _move_terms(
        self,
        q: np.ndarray,
        v_prev: np.ndarray,
        x_hat: np.ndarray,
        x_d: np.ndarray,
        x_next: np.ndarray,
        k: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(u, u_s, ∇w)`` of a move cycle: the feedback toward ``x_d`` less the measurement
        drift, the chord feed-forward ``(x_next − x_d)/dt``, and ``∇w`` when ``k > 0``."""
        kept = self._cycle_kinematics  # this cycle's pass (_measured)
        if kept is not None and kept[0] is q:
            x_m, jac, _, grad = kept[1]
            grad = grad if k > 0.0 else None
        elif k > 0.0:
            x_m, jac, _, grad = self.robot.kinematics(q)
        else:
            (x_m, jac), grad = self.robot.position_and_jacobian(q), None
        drift = step_drift(self.task.measure, q, v_prev, x_m, jac, self.dt)
        u = self.gain * self.task.error(x_d, x_hat) - drift
        return u, (x_next - x_d) / self.dt, grad

    def _feed_forward_size(self, ff: np.ndarray) -> tuple[float, float, float]:
        """``(size, clock ratio, clock threshold)`` of the feed-forward for the clock's rule
        (:meth:`~qpik.motion.move.LineMove.clock`): ``‖u_s‖`` [m/s] against ``K ε``."""
        size = float(np.linalg.norm(ff))
        return size, size, self.gain * self.tolerance

    def _solve_extra(self, x_d: np.ndarray) -> dict[str, Any]:
        """Extra keywords of the move's ``task.solve`` (none for the position task)."""
        return {}

    def _joint_move(
        self,
        line: LineMove,
        q: np.ndarray,
        v_prev: np.ndarray,
        a_prev: np.ndarray | None,
        x_hat: np.ndarray,
    ) -> MotionStep:
        assert line.fallback is not None
        v, q_next = joint_move_command(line.fallback, line.steps * self.dt, q, self.dt, self.gain)
        v = self.controller.box(q, v_prev, a_prev).clip(v)
        out = self._result(v, self.task.measure(q_next), x_hat, kind=CommandKind.JOINT_MOVE)
        line.advance(0.0)
        return out
