"""The damped task-priority QP controller, :class:`QPController` (:mod:`qpik.controller` says
what a step takes and what it guarantees)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .._validation import check_matrix, check_scalar, check_vector
from ..bounds import JointBox, joint_box
from ..config import ControllerConfig
from ..engine.tasks import Programs, TaskProgram
from ..errors import InvalidInputError
from ..hierarchy import Cascade, evaluate_levels
from ..limits.stacked import compiled_rows
from ..qp import LevelRows
from ..robots.protocol import Robot
from ..solvers import (
    QP,
    DaqpSolver,
    OsqpSolver,
    ProxqpSolver,
    QPSolver,
    QpsolversSolver,
    make_solver,
)
from ..step import (
    StepResult,
)
from .base import ControllerBase, first_command, run_solver

if TYPE_CHECKING:  # pragma: no cover
    from ..limits.base import LimitLike
    from ..tasks.base import TaskLevels

_NO_ROWS = (None, None, True)
_BUILT_IN = (DaqpSolver, OsqpSolver, ProxqpSolver, QpsolversSolver)


def _levels_path(controller: QPController) -> Any:
    """The compiled cascade of the tasks form (:mod:`qpik.engine.levels`) when the compiled
    path is on (:data:`qpik.hotpath.ENABLED`) and compiles here, else ``None``."""
    from .. import hotpath
    from ..engine.levels import LevelsStep

    if not hotpath.ENABLED:
        return None
    return LevelsStep.for_controller(controller, run_solver)


_INF = float("inf")
_POSITION = (3,)  # the shape of a position task's u; a (6,) twist is the pose task


class QPController(ControllerBase):
    """Damped task-priority QP under the never-empty joint box (``docs/design.md`` §4–§5, §10).

    Each stage of a strict step has its own solver instance (workspace and warm start): stage 1
    uses ``solver``, the next ones are made on first use.

    Parameters
    ----------
    robot : Robot
        The arm: any :class:`~qpik.robots.Robot` (a DH chain, a URDF arm, a MuJoCo model; the
        controller uses ``n``, ``limits``, ``kinematics(q)``, the tasks ``pose``,
        ``pose_jacobian``, ``position``, ``jacobian``).
    config : ControllerConfig
        Damping [m], null-space gain, solver name, priority (of the ``u`` form), ``dt`` [s],
        limit overrides...
    """

    def __init__(self, robot: Robot, config: ControllerConfig | None = None) -> None:
        super().__init__(robot, config)
        cfg = self.config
        self.solver: QPSolver = self._make_solver()
        self._stage2: QPSolver | None = self._make_solver() if cfg.priority == "strict" else None
        self._lower: list[QPSolver] = []  # stages 3, 4, ...
        self._hot_stage2 = self._stage2  # the stage-2 solver the compiled strict step stands in for
        from ..hotpath import qp_hot_path, robot_arrays  # the fused steps (qpik.hotpath)

        self._hot = qp_hot_path(self)
        self._levels = _levels_path(self)  # the tasks form's compiled cascade (qpik.compiled)
        # the tasks form in one kernel call (qpik.engine.tasks)
        self._programs = Programs.for_controller(self, self._levels, robot_arrays(robot))

    @property
    def engine(self) -> str:
        """The compiled step the ``u`` form runs (read-only, :mod:`qpik.hotpath`):
        ``"daqp-direct"`` (daqp's C routines from the kernel), ``"daqp-model"``, ``"proxqp"``
        or ``"osqp"``; ``"numpy"`` when every step takes the general path (no numba,
        ``QPIK_HOTPATH=0``, a robot or solver the compiled step does not cover)."""
        return "numpy" if self._hot is None else str(self._hot.backend)

    @property
    def tasks_engine(self) -> str:
        """The compiled cascade the tasks form runs (read-only, :mod:`qpik.engine.levels`):
        ``"daqp-direct"`` or the stage solver's name; ``"numpy"`` on the general path."""
        return "numpy" if self._levels is None else str(self._levels.backend)

    @property
    def compiled_steps(self) -> int:
        """Steps of this controller answered by a compiled tasks path: a task program
        (:mod:`qpik.engine.tasks`) or the compiled cascade (:mod:`qpik.engine.levels`, which
        also runs the ``u`` form's strict and weighted-with-rows steps); the others took the
        general cascade (read-only, a testing seam)."""
        levels = 0 if self._levels is None else self._levels.answered
        return levels + (0 if self._programs is None else self._programs.answered)

    def _make_solver(self) -> QPSolver:
        cfg = self.config
        return make_solver(cfg.solver, cfg.solver_options, fast=cfg.fast_path)

    def reset(self) -> None:
        """Forget the solver workspaces and warm starts."""
        for solver in (self.solver, self._stage2, *self._lower):
            if solver is not None:
                solver.reset()
        if self._hot is not None:
            self._hot.reset()
        if self._levels is not None:
            self._levels.reset()
        if self._programs is not None:
            self._programs.reset()

    def box(self, q: object, v_prev: object, a_prev: object | None = None) -> JointBox:
        """The joint box this controller would use at ``(q, v_prev)`` (the compiled kernel's
        when this controller has one: the same formulas, without the per-joint Python loop).

        ``q``, ``v_prev`` and ``a_prev`` are checked as :meth:`step` checks them (real, finite,
        shape ``(n,)``; ``InvalidInputError`` otherwise)."""
        n = self.n
        q, v_prev = check_vector("q", q, n), check_vector("v_prev", v_prev, n)
        a_prev = None if a_prev is None else check_vector("a_prev", a_prev, n)
        return self._box(q, v_prev, a_prev)

    def _box(self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None) -> JointBox:
        """:meth:`box` of inputs the step has already checked."""
        cfg = self.config
        if self._levels is not None:
            return self._levels.box(q, v_prev, a_prev, self.limits, cfg.dt, cfg.use_jerk)
        return joint_box(q, v_prev, cfg.dt, self.limits, a_prev, cfg.use_jerk)

    def step(
        self,
        q: object,
        v_prev: object,
        u: object | None = None,
        z: object | None = None,
        *,
        tasks: TaskLevels | None = None,
        limits: Sequence[LimitLike] = (),
        a_prev: object | None = None,
        G: object | None = None,
        h: object | None = None,
        u_scalable: object | None = None,
        W: object | None = None,
        damping: float | None = None,
        nullspace_gain: float | None = None,
    ) -> StepResult:
        """One control step.

        Parameters
        ----------
        q, v_prev : (n,) arrays
            See the module docstring.
        u, z : (3,) or (6,), and (n,) arrays
            The ``u`` form (module docstring): a position task, or a pose task's twist.
        tasks : list of tasks, or list of lists of tasks
            The tasks form: one weighted level, or strict levels (:mod:`qpik.hierarchy`).
        limits : sequence of limits
            Row constraints ``G v ≤ h`` (:class:`~qpik.limits.LinearLimit` or a user's own
            :class:`~qpik.limits.Limit`), added to the joint box; both forms.
        a_prev : (n,) array, optional
            Previous acceleration [rad/s²] for the jerk bound (``config.use_jerk``).
        G, h : (p, n) and (p,) arrays, optional
            ``u`` form: extra rows ``G v <= h`` (e.g. a corridor around a line).
        u_scalable : (m,) array, optional
            ``u`` form: feed-forward task velocity [m/s] multiplied by ``s ∈ [0, 1]`` (``m``
            the size of ``u``).
        W : (m, m) array, optional
            ``u`` form: symmetric positive semi-definite task weight.
        damping : float, optional
            Per-step override of ``λ`` [m] (e.g. the paper's handover interpolation).
        nullspace_gain : float, optional
            ``u`` form: per-step override of ``k``.

        Returns
        -------
        StepResult
        """
        # per-step overrides are validated on every path (a float in [0, ∞) is already valid)
        if damping is not None and not (damping.__class__ is float and 0.0 <= damping < _INF):
            damping = self._damping(damping)
        if nullspace_gain is not None and not (
            nullspace_gain.__class__ is float and 0.0 <= nullspace_gain < _INF
        ):
            nullspace_gain = check_scalar("nullspace_gain", nullspace_gain, low=0.0)
        if (
            tasks is not None
            and self._programs is not None
            and u is None
            and z is None
            and G is None
            and h is None
            and u_scalable is None
            and W is None
            and nullspace_gain is None
        ):  # the tasks form in one kernel call (qpik.engine.tasks), the limits' rows
            rows = compiled_rows(limits, q, v_prev, self.config.dt) if limits else _NO_ROWS
            program = None if limits and rows[0] is None else self._program(tasks)
            if program is not None:
                answer = program.step(q, v_prev, a_prev, damping, *rows)
                if answer is not None:
                    return answer
        hot = self._hot
        rows_from, soft = None, None
        if limits and hot is not None and tasks is None and G is None and h is None:
            # collision rows from their kernel, for the compiled u-form step (None: general path)
            G, h, soft = compiled_rows(limits, q, v_prev, self.config.dt)
            rows_from, limits = (limits, ()) if G is not None else (None, limits)
        if (
            hot is not None
            and tasks is None
            and not limits
            and (hot.damping if damping is None else damping) > 0.0
            and (not hot.strict or self._stage2 is self._hot_stage2)
        ):
            # the compiled step (qpik.compiled); None where the general path must decide. A
            # pose task's twist, rows, a weight, task scaling and the strict cascade are in
            # step_general.
            if (
                G is None
                and h is None
                and u_scalable is None
                and W is None
                and not hot.strict
                and (u.__class__ is not np.ndarray or u.shape == _POSITION)
            ):
                res = hot.step(q, v_prev, u, z, a_prev, damping, nullspace_gain)
            else:
                res = hot.step_general(
                    q, v_prev, u, z, a_prev, G, h, W, u_scalable, damping, nullspace_gain, soft
                )  # the parameters in step_general's order
            if res is not None:
                return res
        if rows_from is not None:  # the general path relaxes them: it takes the limits back
            limits, G, h = rows_from, None, None
        if tasks is not None:
            given = {"u": u, "z": z, "G": G, "h": h, "u_scalable": u_scalable, "W": W}
            return self._step_tasks(
                q, v_prev, tasks, limits, a_prev, damping, given, nullspace_gain
            )
        return self._step_u(
            q, v_prev, u, z, limits, a_prev, G, h, u_scalable, W, damping, nullspace_gain
        )

    # ----------------------------------------------------------------- the two forms
    def _step_u(
        self,
        q: object,
        v_prev: object,
        u: object,
        z: object,
        limits: Sequence[Any],
        a_prev: object,
        G: object,
        h: object,
        u_scalable: object,
        W: object,
        damping: float | None,
        nullspace_gain: float | None,
    ) -> StepResult:
        t0 = time.perf_counter()
        q, v_prev, u, z, lam, k = self._inputs(q, v_prev, u, z, damping, nullspace_gain)
        n = self.n
        a_prev = None if a_prev is None else check_vector("a_prev", a_prev, n)
        if (G is None) != (h is None):
            raise InvalidInputError("G and h must be given together")
        if G is not None:
            G = check_matrix("G", G, (None, n))
            h = check_vector("h", h, G.shape[0])
        m = u.shape[0]
        u_s = None if u_scalable is None else check_vector("u_scalable", u_scalable, m)
        if W is not None:
            W = check_matrix("W", W, (m, m))
            if not np.allclose(W, W.T) or np.min(np.linalg.eigvalsh(W)) < -1e-12:
                raise InvalidInputError("W must be symmetric positive semi-definite")
        g_rows, h_rows, lo_rows, soft = self._limit_rows(
            limits, q, G, cast("np.ndarray | None", h), v_prev
        )

        x, jac, w, grad = self._task_kinematics(q, m)
        if z is None:
            z = k * grad
        box = self._box(q, v_prev, a_prev)
        relaxed = self._relax(g_rows, h_rows, lo_rows, soft, box)
        h_rows = h_rows if relaxed is None else relaxed.h
        rows = LevelRows(jac, u, u_s, W)
        strict = self.config.priority == "strict" or lam == 0.0  # λ = 0: see ControllerConfig
        out = None
        if strict and self._own_solvers():  # the stages assembled compiled (qpik.engine.levels)
            out = self._levels.solve([rows], z, box, g_rows, h_rows, lo_rows, lam, True)
        if out is None:
            cascade = self._cascade(box, g_rows, h_rows, lo_rows)
            out = cascade.strict([rows], z) if strict else cascade.weighted(rows, z, lam)
        out = out.explained(box, g_rows, h_rows, lo_rows)
        u_first = u if u_s is None else u + u_s
        return self._finish(
            out, box, jac, u, u_first, lam, z, q, x, w, t0, [], u_s is not None, relaxed
        )

    def _step_tasks(
        self,
        q: object,
        v_prev: object,
        tasks: object,
        limits: Sequence[Any],
        a_prev: object,
        damping: float | None,
        given: dict[str, object],
        nullspace_gain: object,
    ) -> StepResult:
        t0 = time.perf_counter()
        given = {**given, "nullspace_gain": nullspace_gain}
        q, v_prev, parsed = self._task_inputs(q, v_prev, tasks, given)
        n = self.n
        a_prev = None if a_prev is None else check_vector("a_prev", a_prev, n)
        lam = self._damping(damping)
        levels, zsum = evaluate_levels(parsed, self.robot, q)
        g_rows, h_rows, lo_rows, soft = self._limit_rows(limits, q, None, None, v_prev)
        x, _jac, w, _grad = self.robot.kinematics(q)
        fast = self._levels is not None and self._own_solvers()
        box = self._box(q, v_prev, a_prev)
        relaxed = self._relax(g_rows, h_rows, lo_rows, soft, box)
        h_rows = h_rows if relaxed is None else relaxed.h
        strict = parsed.strict or (lam == 0.0 and bool(levels))  # λ = 0: see ControllerConfig
        if strict and not parsed.strict:
            levels = levels[:1]
        out = None
        if fast and levels:
            z_level = zsum if strict or zsum is not None else np.zeros(n)
            out = self._levels.solve(levels, z_level, box, g_rows, h_rows, lo_rows, lam, strict)
        if out is None:
            cascade = self._cascade(box, g_rows, h_rows, lo_rows)
            if strict:
                out = cascade.strict(levels, zsum)
            else:
                rows = levels[0] if levels else LevelRows(np.zeros((0, n)), np.zeros(0))
                levels = [rows] if levels else []
                out = cascade.weighted(rows, np.zeros(n) if zsum is None else zsum, lam)
        out = out.explained(box, g_rows, h_rows, lo_rows)
        first = levels[0] if levels else LevelRows(np.zeros((0, n)), np.zeros(0))
        z_fb = np.zeros(n) if zsum is None else zsum
        scalable = first.scalable is not None
        return self._finish(
            out, box, first.A, first.b, first_command(first), lam, z_fb, q, x, w, t0, levels,
            scalable, relaxed,
        )  # fmt: skip

    # ----------------------------------------------------------------- internals
    def _program(self, tasks: object) -> TaskProgram | None:
        """The :class:`~qpik.engine.tasks.TaskProgram` of ``tasks`` while the stage solvers
        are this controller's own (``None``: the general path's step)."""
        program = self._programs.find(tasks)  # type: ignore[union-attr]
        return program if program is not None and self._own_solvers() else None

    def _own_solvers(self) -> bool:
        """Whether the compiled cascade may run the step: the stage solvers are the ones this
        controller made (with a replaced one the general cascade runs, and reports its
        failures)."""
        levels = self._levels
        if levels is None or self.solver is not levels.solver:
            return False
        stage2 = self._stage2
        if stage2 is not None and type(stage2) not in _BUILT_IN:
            return False
        for s in self._lower:
            if type(s) not in _BUILT_IN:
                return False
        return True

    def _cascade(
        self,
        box: JointBox,
        G: np.ndarray | None,
        h: np.ndarray | None,
        h_lo: np.ndarray | None,
    ) -> Cascade:
        cfg = self.config
        return Cascade(
            box=box,
            run=self._run_stage,
            regularization=cfg.strict_regularization,
            scale_weight=cfg.scale_weight,
            G=G,
            h=h,
            h_lo=h_lo,
        )

    def _stage_solver(self, stage: int) -> QPSolver:
        """The solver of ``stage`` (0-based): ``solver``, ``_stage2``, then ``_lower``."""
        if stage == 0:
            return self.solver
        if stage == 1:
            if self._stage2 is None:
                self._stage2 = self._make_solver()
            return self._stage2
        while len(self._lower) < stage - 1:
            self._lower.append(self._make_solver())
        return self._lower[stage - 2]

    def _run_stage(self, stage: int, qp: QP) -> tuple[np.ndarray | None, str]:
        return run_solver(self._stage_solver(stage), qp)
