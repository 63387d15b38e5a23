"""The closed-form reference controller (``docs/design.md`` §3): no bounds, same inputs."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from ..bounds import JointBox
from ..config import ControllerConfig
from ..dls import dls_unchecked
from ..errors import InvalidInputError
from ..hierarchy import evaluate_levels, level_reports
from ..qp import LevelRows
from ..robots.protocol import Robot
from ..step import LevelReport, StepResult, StepStatus
from .base import ControllerBase, first_command

if TYPE_CHECKING:  # pragma: no cover
    from ..tasks.base import TaskLevels


class DLSController(ControllerBase):
    """Closed-form reference: ``v = dls_step(J, u, λ, z)``, no bounds (``docs/design.md`` §3).

    With ``tasks=`` (one weighted level), ``J`` and ``u`` are the level's stacked weighted
    rows ``W^{1/2} J`` and ``W^{1/2} u``, ``z`` its null-space terms.
    """

    def __init__(self, robot: Robot, config: ControllerConfig | None = None) -> None:
        super().__init__(robot, config)
        from ..hotpath import dls_hot_path  # the compiled step, when it applies (qpik.hotpath)

        self._hot = dls_hot_path(self)

    @property
    def engine(self) -> str:
        """``"compiled"`` when the steps run the compiled closed form (:mod:`qpik.hotpath`),
        ``"numpy"`` on the general path (read-only)."""
        return "numpy" if self._hot is None else "compiled"

    def reset(self) -> None:
        """No internal state; present for interface parity."""

    def step(
        self,
        q: object,
        v_prev: object,
        u: object | None = None,
        z: object | None = None,
        *,
        tasks: TaskLevels | None = None,
        damping: float | None = None,
        nullspace_gain: float | None = None,
        **_ignored: object,  # the QP controller's box and row keywords: no bounds here
    ) -> StepResult:
        """One closed-form step; see the module docstring for the arguments."""
        if tasks is not None:
            return self._step_tasks(q, v_prev, tasks, damping, u, z, nullspace_gain)
        if self._hot is not None:
            res = self._hot.step(q, v_prev, u, z, None, damping, nullspace_gain)
            if res is not None:
                return res
        t0 = time.perf_counter()
        q, v_prev, u, z, lam, k = self._inputs(q, v_prev, u, z, damping, nullspace_gain)
        x, jac, w, grad = self._task_kinematics(q, u.shape[0])
        if z is None:
            z = k * grad
        v = dls_unchecked(jac, u, lam, z)
        return self._result(v, jac, u, q, x, w, t0, ())

    def _step_tasks(
        self,
        q: object,
        v_prev: object,
        tasks: object,
        damping: float | None,
        u: object,
        z: object,
        nullspace_gain: object,
    ) -> StepResult:
        t0 = time.perf_counter()
        given = {"u": u, "z": z, "nullspace_gain": nullspace_gain}
        q, v_prev, parsed = self._task_inputs(q, v_prev, tasks, given)
        if parsed.strict:
            raise InvalidInputError(
                "DLSController takes one weighted level (a flat list of tasks), got "
                f"{len(parsed.levels)} strict levels"
            )
        lam = self._damping(damping)
        levels, zsum = evaluate_levels(parsed, self.robot, q)
        rows = levels[0] if levels else LevelRows(np.zeros((0, self.n)), np.zeros(0))
        zz = np.zeros(self.n) if zsum is None else zsum
        x, _jac, w, _grad = self.robot.kinematics(q)
        v = dls_unchecked(rows.A, first_command(rows), lam, zz)
        return self._result(
            v, rows.A, first_command(rows), q, x, w, t0, level_reports(levels, v, 1.0)
        )

    def _result(
        self,
        v: np.ndarray,
        jac: np.ndarray,
        u: np.ndarray,
        q: np.ndarray,
        x: np.ndarray,
        w: float,
        t0: float,
        reports: tuple[LevelReport, ...],
    ) -> StepResult:
        unreachable = self._unreachable(jac, u, q)
        return StepResult(
            v=v,
            status=StepStatus.UNREACHABLE if unreachable else StepStatus.OPTIMAL,
            box=JointBox.unbounded(self.n),
            active=np.zeros(self.n, bool),
            scale=1.0,
            x=x,
            w=w,
            solve_time=time.perf_counter() - t0,
            unreachable=unreachable,
            levels=reports,
            levels_solved=len(reports),
        )
