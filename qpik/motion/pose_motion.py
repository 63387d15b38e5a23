r"""The online cold start of a pose: :class:`PoseColdStart` (``docs/design.md`` §10, §12).

``ColdStart(controller, start)`` with a (4, 4) ``start`` is a :class:`PoseColdStart`: the same
phases, clock, stall rule, time cap, handover, ``retarget`` and ``stop`` as the position cold
start (:mod:`qpik.motion.online`, :mod:`qpik.motion.move`), with the pose in place of the
point:

* the plan is the pose line of :func:`~qpik.motion.pose_line.plan_pose_line` (the position on
  the segment, the orientation by slerp, one time-optimal law ``σ(t)``), held with its clocks
  by a :class:`~qpik.motion.pose_line.PoseLineMove` (:attr:`PoseColdStart.move_type`);
* each cycle of the move commands ``u = K e(X_d(τ), X̂) − d`` (6,), ``e`` the pose error of
  :func:`~qpik.tasks.pose.pose_error`, ``d`` the pose drift of a step
  (:meth:`~qpik.motion.pose.PoseReference.drift`), and the scalable twist
  ``u_s = e(X_d(τ + dt), X_d(τ)) / dt`` (the reference's chord over the step) through a
  :class:`~qpik.tasks.PoseTask` (:meth:`~qpik.motion.pose.PoseReference.solve`);
* the clock ignores the scale while ``‖u_s,p‖ ≤ 0.1 K ε`` and ``‖u_s,ω‖ ≤ 0.1 K ε_R``;
* the move converges when the path is done, ``‖p* − p̂‖ < ε`` [m] and
  ``‖rotvec(R* R̂ᵀ)‖ < ε_R`` [rad];
* an infeasible line runs the joint-space fallback to an in-limit IK solution of the pose
  (:meth:`~qpik.motion.pose_line.PoseLineMove.fallback_joints`);
* tracking commands ``u = ẋ_r + K e(X_r, X̂)`` on the trajectory's pose and twist (a
  :class:`~qpik.motion.pose.PoseTrajectory`; None holds ``start``,
  :class:`~qpik.motion.pose.PoseHold`), its clock ramped in from rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import check_scalar
from ..errors import InvalidInputError
from ..tasks.pose import check_pose
from ..trajectory import ramp_clock
from .handover import checked_reference
from .move import LineMove
from .online import ColdStart
from .pose import PoseHold, PoseReference, PoseTrajectory, pose_sample
from .pose_line import PoseLineMove, plan_pose_line
from .reference import LinePlanner
from .step import MotionPhase, MotionStep
from .tracking import check_trajectory

if TYPE_CHECKING:  # pragma: no cover
    from ..controller import QPController


@dataclass(frozen=True)
class PoseMotionStep(MotionStep):
    """A :class:`~qpik.motion.step.MotionStep` of a pose move.

    ``reference`` and ``target`` are (4, 4) poses, ``error`` is the position error ``‖p* − p̂‖``
    [m] and ``orientation_error`` the angle ``‖rotvec(R* R̂ᵀ)‖`` [rad].
    """

    orientation_error: float = 0.0


class PoseColdStart(ColdStart):
    """Online cold start, handover and tracking of a pose (module doc).

    Parameters
    ----------
    controller : QPController
        As for :class:`~qpik.motion.online.ColdStart`.
    start : (4, 4) array
        The target pose ``X_start`` (a rigid transform, world frame, [m]).
    trajectory : PoseTrajectory, optional
        The pose reference to track after the handover (``position``, ``velocity``,
        ``orientation``, ``angular_velocity``); None holds ``start``.
    orientation_tolerance : float
        ``ε_R`` [rad] (``tolerance`` is ``ε`` [m] of the position).
    **options
        The other keywords of :class:`~qpik.motion.online.ColdStart` (``gain``, ``tolerance``,
        ``damping``, ``nullspace_gain``, ``speed_fraction``, ``time_cap``, ``handover``,
        ``blend_time``, ``ramp_time``, ``posture_gain``, ``q``, ``planner``). The default
        planner is :func:`~qpik.motion.pose_line.plan_pose_line`.
    """

    step_type = PoseMotionStep
    move_type: type[LineMove] = PoseLineMove
    task: PoseReference

    def __init__(
        self,
        controller: QPController,
        start: object,
        *,
        trajectory: PoseTrajectory | None = None,
        orientation_tolerance: float = 1e-3,
        q: object | None = None,
        planner: LinePlanner | None = None,
        **options: Any,
    ) -> None:
        pose = check_pose("start", start)
        check_trajectory(trajectory)
        if options.get("actuator_lag") is not None:
            raise InvalidInputError(
                "actuator_lag: the actuator model compensates position moves only (its lagged "
                "reference is a point on the line); a pose move runs without it"
            )
        eps_r = check_scalar("orientation_tolerance", orientation_tolerance, low=0.0, low_open=True)
        q0 = None if q is None else controller.robot.check_q(q, "q")
        chosen = plan_pose_line if planner is None else planner
        super().__init__(controller, pose[:3, 3], planner=chosen, **options)
        self.task = PoseReference(self.robot)
        self.orientation_tolerance = eps_r
        self._trajectory = trajectory
        self._start(pose)
        if q0 is not None:
            self._plan_from(q0)

    # ----------------------------------------------------------------- state
    def _start(self, target: np.ndarray) -> None:
        super()._start(target)
        if target.shape == (4, 4):
            self._hold = PoseHold(target)

    def _within(self, target: np.ndarray, x_hat: np.ndarray) -> bool:
        e_p, e_r = PoseReference.norms(self.task.error(target, x_hat))
        return e_p < self.tolerance and e_r < self.orientation_tolerance

    # --------------------------------------------------------------- commands
    def retarget(self, new_start: object, *, trajectory: PoseTrajectory | None = None) -> None:
        """Move to the pose ``new_start`` (4, 4) from the current, possibly moving state
        (as :meth:`ColdStart.retarget <qpik.motion.online.ColdStart.retarget>`)."""
        target = check_pose("new_start", new_start)
        check_trajectory(trajectory)
        if trajectory is not None:
            self._trajectory = trajectory
        self._start(target)

    # -------------------------------------------------------------- internals
    def _measured(self, q: np.ndarray, x_measured: object | None) -> np.ndarray:
        """``X̂`` (4, 4): ``x_measured`` checked, or the model's ``X(q)`` when None."""
        if x_measured is None:
            return self.task.measure(q)
        return check_pose("x_measured", x_measured)

    def _errors(self, target: np.ndarray, x_hat: np.ndarray) -> dict[str, float]:
        """Position [m] and orientation [rad] errors of ``x̂`` against ``target``."""
        e_p, e_r = PoseReference.norms(self.task.error(target, x_hat))
        return {"error": e_p, "orientation_error": e_r}

    def _move_terms(
        self,
        q: np.ndarray,
        v_prev: np.ndarray,
        x_hat: np.ndarray,
        x_d: np.ndarray,
        x_next: np.ndarray,
        k: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(u, u_s, ∇w)``: the pose feedback less the drift, the chord twist, ``∇w``."""
        grad = self.robot.manipulability_gradient(q) if k > 0.0 else None
        u = self.gain * self.task.error(x_d, x_hat) - self.task.drift(q, v_prev, self.dt)
        return u, self.task.chord(x_d, x_next, self.dt), grad

    def _feed_forward_size(self, ff: np.ndarray) -> tuple[float, float, float]:
        """The clock's rule on both parts: free iff ``‖u_s,p‖ / ε`` and ``‖u_s,ω‖ / ε_R`` are
        both at most ``FREE_CLOCK_SHARE K`` (the ratio [1/s] against ``K ε`` with ``ε = 1``)."""
        ff_p, ff_r = PoseReference.norms(ff)
        ratio = max(ff_p / self.tolerance, ff_r / self.orientation_tolerance)
        return max(ff_p, ff_r), ratio, self.gain

    def _solve_extra(self, x_d: np.ndarray) -> dict[str, Any]:
        return {"reference": x_d}

    def _tracking_reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(X_r, ẋ_r)``: pose (4, 4) and twist (6,) of the trajectory on the ramped clock."""
        traj = self._trajectory if self._trajectory is not None else self._hold
        sig, dsig, _ = ramp_clock(t, self.ramp_time)
        x, twist = checked_reference(traj, t, sig, *pose_sample(traj.sample(sig)))
        return x, twist * dsig

    def _track(
        self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None, x_hat: np.ndarray
    ) -> MotionStep:
        t = self._t_track
        x_r, v_r = self._tracking_reference(t)
        u = v_r + self.gain * self.task.error(x_r, x_hat)
        lam, k = self._blend(t)
        res = self.task.solve(
            self.controller,
            q,
            v_prev,
            u,
            u_scalable=None,
            a_prev=a_prev,
            damping=lam,
            nullspace_gain=k,
            reference=x_r,
        )
        ramping = t < max(self.blend_time, self.ramp_time)
        self._phase = MotionPhase.HANDOVER if ramping else MotionPhase.TRACKING
        out = self._result(res.v, x_r, x_hat, target=x_r, scale=float(res.scale), step=res)
        self._t_track = t + self.dt
        return out


ColdStart.variants[(4, 4)] = PoseColdStart
