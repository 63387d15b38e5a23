r"""The handover and tracking phases of the online cold start (docs/design.md §6, §12).

:class:`TrackingPhase`, a base of :class:`~qpik.motion.online.ColdStart`, holds the cycles
after the move (phase :attr:`MotionPhase.HANDOVER`, then :attr:`MotionPhase.TRACKING`):
tracking starts in the cycle the move ends, with ``u = ẋ_r + K (x_r − x̂)`` on the trajectory
with its clock ramped in from rest (:func:`~qpik.motion.handover.ramped_reference`) and
``λ, k`` blended from their cold-start values to the controller's own
(:func:`~qpik.motion.handover.blended_gains`). The phase stays ``HANDOVER`` while
``t < max(blend_time, ramp_time)``. The trajectory to track is any object
with ``sample(t)`` (:func:`check_trajectory`).

With an actuator model (:mod:`qpik.motion.actuator`) tracking runs as the move does: the QP
under the reduced limits from its own last output, its velocity through the lag's inverse and
clipped into the command's box, the reported step the command's. The feedback compares ``x̂``
with the trajectory itself, not with its lag: the common lag ``T_r`` left by the compensation
is then inside the loop, whose feed-forward and integrating plant leave no steady error on a
constant velocity (the lagged reference would leave ``T_r ẋ_r``). At the handover the two
references differ by less than the move's tolerance, so ``u`` changes by at most ``K ε``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InvalidInputError
from .handover import blended_gains, ramped_reference
from .step import MotionPhase, MotionStep

if TYPE_CHECKING:  # pragma: no cover
    from ..controller import QPController
    from .actuator import ActuatorLag
    from .reference import TaskReference, TaskTrajectory


def check_trajectory(trajectory: object) -> None:
    """Raise :class:`~qpik.errors.InvalidInputError` unless ``trajectory`` is None or has
    a ``sample(t)`` method."""
    if trajectory is not None and not callable(getattr(trajectory, "sample", None)):
        raise InvalidInputError(
            f"trajectory must have a sample(t) method, got {type(trajectory).__name__}"
        )


class TrackingPhase:
    """The handover and tracking cycles of an online cold start (module doc).

    The subclass (:class:`~qpik.motion.online.ColdStart`) sets the attributes below and
    provides ``_result``; :meth:`_end_move` hands over, :meth:`_track` runs one cycle.
    """

    controller: QPController
    task: TaskReference
    dt: float
    gain: float
    damping: float
    nullspace_gain: float
    handover: str
    blend_time: float
    ramp_time: float
    _phase: MotionPhase
    _t_track: float
    _trajectory: TaskTrajectory | None
    _hold: TaskTrajectory  # what tracking holds without a trajectory (a position or a pose)
    actuator: ActuatorLag | None
    _plan_controller: QPController  # the plan's QP (the controller, or under plan_limits)
    # methods of MovePhase (annotations only: a stub here would shadow them in the MRO)
    _plan_state: Callable[..., tuple[np.ndarray, np.ndarray | None]]
    _compensated_result: Callable[..., MotionStep]

    def _result(self, *args: Any, **kwargs: Any) -> MotionStep:
        """The cycle's :class:`~qpik.motion.step.MotionStep` (the subclass's)."""
        raise NotImplementedError  # pragma: no cover

    def _end_move(self) -> MotionStep | None:
        """Hand over: tracking takes this cycle (None: no step of the move's own)."""
        self._phase = MotionPhase.HANDOVER
        self._t_track = 0.0
        return None

    def _blend(self, t: float) -> tuple[float | None, float | None]:
        """``(λ, k)`` at ``t`` [s] after the handover (None: the controller's own)."""
        cfg = self.controller.config
        return blended_gains(
            t,
            blend_time=self.blend_time,
            handover=self.handover,
            start=(self.damping, self.nullspace_gain),
            end=(cfg.damping, cfg.nullspace_gain),
        )

    def _track(
        self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None, x_hat: np.ndarray
    ) -> MotionStep:
        t = self._t_track
        traj = self._trajectory if self._trajectory is not None else self._hold
        x_r, v_r = ramped_reference(traj, t, self.ramp_time)
        lam, k = self._blend(t)
        ramping = t < max(self.blend_time, self.ramp_time)
        self._phase = MotionPhase.HANDOVER if ramping else MotionPhase.TRACKING
        lag = self.actuator
        u = v_r + self.gain * self.task.error(x_r, x_hat)
        if lag is None:
            res = self.controller.step(q, v_prev, u, a_prev=a_prev, damping=lam, nullspace_gain=k)
            out = self._result(res.v, x_r, x_hat, target=x_r, scale=float(res.scale), step=res)
        else:  # as in the move: the plan's QP from its own state, its velocity compensated
            lag.observe(v_prev)
            plan_v, plan_a = self._plan_state(v_prev, a_prev)
            res = self._plan_controller.step(
                q, plan_v, u, a_prev=plan_a, damping=lam, nullspace_gain=k
            )
            out = self._compensated_result(
                res, q, v_prev, a_prev, plan_v, x_r, x_hat, float(res.scale), target=x_r
            )
        self._t_track = t + self.dt
        return out
