"""The per-cycle measurement and result of the online controller (:mod:`qpik.motion.online`)."""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._validation import check_vector
from .step import CommandKind, MotionPhase, MotionStatus, MotionStep

if TYPE_CHECKING:  # pragma: no cover
    from ..controller import StepResult
    from .reference import TaskReference

__all__ = ["CycleReport"]


class CycleReport:
    """``x̂`` of a cycle and the :class:`~qpik.motion.step.MotionStep` it returns: the part of
    :class:`~qpik.motion.online.ColdStart` shared by every phase (the first base, so that its
    methods replace the phases' stubs)."""

    step_type: ClassVar[type[MotionStep]]
    robot: Any
    task: TaskReference
    target: np.ndarray
    _phase: MotionPhase
    _status: MotionStatus
    _t0: float
    _cycle_kinematics: tuple[np.ndarray, Any] | None
    if TYPE_CHECKING:  # the controller's (for the type checker only: no stub in the MRO)

        @property
        def duration(self) -> float | None: ...

        @property
        def progress(self) -> float: ...

    def _measured(self, q: np.ndarray, x_measured: object | None) -> np.ndarray:
        """``x̂``: ``x_measured`` checked, or the model's ``x(q)`` when None.

        During the move the model's pass ``(x, J, w, ∇w)`` at ``q`` is kept for the cycle's
        command (:meth:`_move_terms`): one forward pass a cycle instead of two.
        """
        self._cycle_kinematics = None
        if x_measured is None:
            if self._phase is MotionPhase.COLD_START:
                kin = self.robot.kinematics(q)
                self._cycle_kinematics = (q, kin)
                return np.array(kin[0], dtype=float)
            return self.task.measure(q)
        return check_vector("x_measured", x_measured, self.task.dim)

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
        plan_time: float = 0.0,
        plan_step: StepResult | None = None,
        clipped: bool = False,
    ) -> MotionStep:
        target = self.target if target is None else target
        T = self.duration
        return self.step_type(
            v=v,
            phase=self._phase,
            status=self._status,
            progress=self.progress,
            duration=0.0 if T is None else T,
            scale=scale,
            reference=reference,
            target=target,
            kind=kind,
            step=step,
            **self._errors(target, x_hat),
            solve_time=time.perf_counter() - self._t0,
            plan_time=plan_time,
            plan_step=plan_step,
            clipped=clipped,
        )

    def _errors(self, target: np.ndarray, x_hat: np.ndarray) -> dict[str, float]:
        """The cycle's error fields of its :attr:`step_type`: ``‖target − x̂‖`` [m]."""
        e = self.task.error(target, x_hat)
        return {"error": math.sqrt(float(e @ e))}
