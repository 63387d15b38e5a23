"""What both controllers share: configuration, input checks, limit rows, one guarded solve."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .._validation import check_scalar, check_vector
from ..bounds import JointBox, JointBoxLimit
from ..config import ControllerConfig
from ..dls import dls_unchecked
from ..errors import InvalidInputError
from ..hierarchy import CascadeResult, Levels, level_reports, parse_levels
from ..limits.base import check_limit_rows
from ..limits.relax import Relaxed, relax_rows
from ..qp import LevelRows
from ..robots.limits import JointLimits
from ..robots.protocol import Robot
from ..solvers import QP, QPSolver, make_solver
from ..step import (
    ACTIVE_TOL,
    BOX_VIOLATION_TOL,
    UNREACHABLE_RATIO,
    StepResult,
    StepStatus,
    scale_into_box,
    step_status,
    task_progress_ratio,
)

#: ``np.shape`` of any input (the type checker's view: it takes objects of every type)
_shape: Callable[[Any], tuple[int, ...]] = np.shape


class ControllerBase:
    """Configuration, effective limits and input checks of a controller."""

    def __init__(self, robot: Robot, config: ControllerConfig | None = None) -> None:
        if config is None:
            config = ControllerConfig()
        if not isinstance(config, ControllerConfig):
            raise InvalidInputError(
                f"config must be a ControllerConfig, got {type(config).__name__}"
            )
        self.robot = robot
        self.config = config
        self.limits: JointLimits = (
            config.limits.apply(robot.limits) if config.limits is not None else robot.limits
        )
        self.n = robot.n
        self._phase1: QPSolver | None = None  # the relaxation's solver (qpik.limits.relax)

    @property
    def joint_box_limit(self) -> JointBoxLimit:
        """The joint box this controller applies (its current ``limits``, ``dt``, jerk)."""
        return JointBoxLimit(self.limits, self.config.dt, self.config.use_jerk)

    def _damping(self, damping: float | None) -> float:
        return self.config.damping if damping is None else check_scalar("damping", damping, low=0)

    def _inputs(
        self,
        q: object,
        v_prev: object,
        u: object,
        z: object,
        damping: float | None,
        nullspace_gain: float | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, float, float]:
        if u is None:
            raise InvalidInputError("step needs a task velocity u (3,) or (6,), or tasks=[...]")
        q = check_vector("q", q, self.n)
        v_prev = check_vector("v_prev", v_prev, self.n)
        u = check_vector("u", u, 6 if _shape(u) == (6,) else 3)
        z = None if z is None else check_vector("z", z, self.n)
        lam = self._damping(damping)
        k = (
            self.config.nullspace_gain
            if nullspace_gain is None
            else check_scalar("nullspace_gain", nullspace_gain, low=0)
        )
        return q, v_prev, u, z, lam, k

    def _task_kinematics(
        self, q: np.ndarray, m: int
    ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """``(x, J, w, ∇w)`` of the ``u`` form's task: ``J`` the position Jacobian (3, n) for
        ``m = 3``, the world-frame pose Jacobian ``[J_v; J_ω]`` (6, n) for ``m = 6``."""
        x, jac, w, grad = self.robot.kinematics(q)
        if m == 6:
            jac = np.asarray(self.robot.pose_jacobian(q), dtype=float)
        return x, jac, w, grad

    def _task_inputs(
        self, q: object, v_prev: object, tasks: object, given: dict[str, object]
    ) -> tuple[np.ndarray, np.ndarray, Levels]:
        mixed = sorted(k for k, v in given.items() if v is not None)
        if mixed:
            raise InvalidInputError(
                f"step got tasks= together with {mixed}; express them as tasks and limits "
                "(PositionTask, ManipulabilityTask, LinearLimit) or use the u form alone"
            )
        q = check_vector("q", q, self.n)
        v_prev = check_vector("v_prev", v_prev, self.n)
        return q, v_prev, parse_levels(tasks)

    def _unreachable(self, jac: np.ndarray, u: np.ndarray, q: np.ndarray) -> bool:
        ratio = task_progress_ratio(jac, u, q, self.limits, self.config.dt)
        return ratio < UNREACHABLE_RATIO

    def _relax(
        self,
        G: np.ndarray | None,
        h: np.ndarray | None,
        h_lo: np.ndarray | None,
        soft: np.ndarray | None,
        box: JointBox,
    ) -> Relaxed | None:
        """The relaxable rows met with the least violation the box allows
        (:mod:`qpik.limits.relax`); None without relaxable rows."""
        if soft is None or G is None or h is None:
            return None
        if self._phase1 is None:
            self._phase1 = make_solver("daqp")  # the relaxation's own workspace
        return relax_rows(G, h, h_lo, soft, box, self._phase1)

    def _limit_rows(
        self,
        limits: Sequence[Any],
        q: np.ndarray,
        G: np.ndarray | None,
        h: np.ndarray | None,
        v_prev: np.ndarray | None = None,
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """``G``/``h`` of the ``u`` form and every limit's rows, stacked (``h_lo`` None if
        every row is one-sided), and which rows are relaxable (a limit with ``relaxable =
        True``, :mod:`qpik.limits.relax`; None when none is). A limit with
        ``compute_with_velocity(robot, q, v_prev, dt)`` is given the previous command."""
        if isinstance(limits, (str, bytes)) or not isinstance(limits, Sequence):
            raise InvalidInputError(
                f"limits must be a sequence of limits, got {type(limits).__name__}"
            )
        gs: list[np.ndarray]
        hs: list[Any]  # h is given with G
        los: list[np.ndarray | None]
        gs, hs, los = ([G], [h], [None]) if G is not None else ([], [], [])
        soft = [np.zeros(G.shape[0], dtype=bool)] if G is not None else []
        for i, limit in enumerate(limits):
            if not callable(getattr(limit, "compute", None)):
                raise InvalidInputError(
                    f"limits[{i}] must be a limit (an object with compute(robot, q, dt) -> "
                    f"LimitRows), got {type(limit).__name__}"
                )
            label = f"limits[{i}] ({type(limit).__name__})"
            moving = getattr(limit, "compute_with_velocity", None)  # rows that read v_prev
            if moving is not None and v_prev is not None:
                out = moving(self.robot, q, v_prev, self.config.dt)
            else:
                out = limit.compute(self.robot, q, self.config.dt)
            rows = check_limit_rows(label, out, self.n)
            gs.append(rows.G)
            hs.append(rows.h)
            los.append(rows.h_lo)
            soft.append(np.full(rows.G.shape[0], bool(getattr(limit, "relaxable", False))))
        if not gs:
            return None, None, None, None
        soft_rows = np.concatenate(soft)
        mask = soft_rows if soft_rows.any() else None
        if len(gs) == 1 and los[0] is None:
            return gs[0], hs[0], None, mask
        lo = None
        if any(x is not None for x in los):
            parts = [
                np.full(g.shape[0], -np.inf) if x is None else x
                for g, x in zip(gs, los, strict=True)
            ]
            lo = np.concatenate(parts)
        return np.vstack(gs), np.concatenate(hs), lo, mask

    def _finish(
        self,
        out: CascadeResult,
        box: JointBox,
        jac: np.ndarray,
        u: np.ndarray,
        u_first: np.ndarray,
        lam: float,
        z: np.ndarray,
        q: np.ndarray,
        x: np.ndarray,
        w: float,
        t0: float,
        levels: Sequence[LevelRows],
        scalable: bool,
        relaxed: Relaxed | None = None,
    ) -> StepResult:
        """Clip, fall back if no stage was solved, choose the status, report the levels."""
        scale, fallback, message = out.scale, out.fallback, out.message
        if out.v is None and relaxed is not None:
            # with relaxable rows the fallback is the point that meets them inside the box
            v = relaxed.v_safe
            scale = 0.0 if scalable else 1.0
            fallback = True
        elif out.v is None:
            # The feed-forward u_s is not applied by the fallback: report s = 0 so that a path
            # clock driven by s (motion cold start) waits while the feedback holds the arm.
            v = scale_into_box(dls_unchecked(jac, u, lam, z), box)
            scale = 0.0 if scalable else 1.0
            fallback = True
        else:
            v = box.clip(out.v)
        unreachable = self._unreachable(jac, u_first, q)
        active = (v <= box.lo + ACTIVE_TOL) | (v >= box.hi - ACTIVE_TOL)
        status = step_status(fallback, unreachable, active, scale)
        amount = 0.0
        if relaxed is not None and relaxed.count:
            amount = relaxed.amount
            message = f"{relaxed.message}; {message}" if message else relaxed.message
            if not fallback:
                status = StepStatus.RELAXED
        return StepResult(
            v=v,
            status=status,
            box=box,
            active=active,
            scale=scale,
            x=x,
            w=w,
            solve_time=time.perf_counter() - t0,
            message=message,
            unreachable=unreachable,
            levels=level_reports(levels, v, scale),
            levels_solved=out.solved,
            relaxation=amount,
        )


def first_command(rows: LevelRows) -> np.ndarray:
    """The first level's full command ``b + b_s`` (``b`` without a scalable part)."""
    return rows.b if rows.scalable is None else rows.b + rows.scalable


def _not_finite(qp: QP) -> str:
    """What of ``qp`` is not finite (``""``: all of it is; the rows' bounds may be infinite).
    A solver handed NaN or an overflowed entry may never return, so it is not handed one."""
    for name, arr in (("P", qp.P), ("c", qp.c), ("lb", qp.lb), ("ub", qp.ub), ("G", qp.G)):
        if arr is not None and not np.isfinite(arr).all():
            return name
    for name, arr in (("h", qp.h), ("h_lo", qp.h_lo)):
        if arr is not None and np.isnan(arr).any():
            return name
    return ""


def run_solver(solver: QPSolver, qp: QP) -> tuple[np.ndarray | None, str]:
    """``solver`` on ``qp``: ``(x, "")``, or ``(None, message)`` when the QP is not finite
    (rows or weights so large that ``P = AᵀWA`` overflows: the solver is not called), or the
    solver raises, reports failure, or returns a non-finite, mis-shaped or out-of-box point
    (reset after a fault)."""
    bad = _not_finite(qp)
    if bad:
        return None, (
            f"the QP is not finite ({bad} overflows or holds NaN: task rows or weights too "
            f"large, beyond ~1e150); {solver.name} was not called"
        )
    try:
        out = solver.solve(qp)
    except Exception as exc:
        solver.reset()
        return None, f"{solver.name} raised {type(exc).__name__}: {exc}"
    x = out.x
    if not out.found or x is None:
        return None, out.message or f"{solver.name}: no solution"
    x = np.asarray(x, dtype=float)
    if x.shape != (qp.n,) or not np.all(np.isfinite(x)):
        solver.reset()
        return None, f"{solver.name} returned a non-finite or mis-shaped point"
    if np.any(x < qp.lb - BOX_VIOLATION_TOL) or np.any(x > qp.ub + BOX_VIOLATION_TOL):
        solver.reset()
        return None, f"{solver.name} returned a point outside the box"
    return x, ""
