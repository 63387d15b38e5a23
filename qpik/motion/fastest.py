r"""The straight move on a faster joint path: the arm's redundancy used for time (design.md §11).

A redundant arm holds the line ``x(q(s)) = p_0 + s d``, ``s ∈ [0, L]``, along infinitely many
joint paths. The IK continuation of :mod:`qpik.motion.line` picks one (small steps from the
previous point), and :func:`~qpik.motion.planner.time_optimal_line` times it optimally, which
is optimal for that path only. :func:`fastest_line` searches the paths through the null space
for a shorter time-optimal duration.

**The paths searched.** With ``u = s / L``, a null-space basis ``N(q)`` (n, n − 3) of the
position Jacobian (the last right singular vectors, their signs kept continuous along the
path) and a smooth speed ``w(u) = C b(u)`` in it (``b`` the :data:`BASIS` Bernstein
polynomials of degree ``BASIS − 1``, ``C`` (n − 3, BASIS) the parameters [rad]), the path is
integrated at the ``N`` + 1 planning points ``u_k = k / N``:

.. math::

    q_k = q_{k-1} + J^+(q_{k-1})\,(p_k - x(q_{k-1})) + \tfrac{1}{N}\, N(q_{k-1})\, w(u_{k-1/2}),

then corrected onto ``p_k`` by two Gauss–Newton steps and clipped
:data:`~qpik.motion.line.LINE_MARGIN` inside the position limits; ``C = 0`` is the
continuation's path. A point the correction leaves more than
:data:`~qpik.motion.line.PLAN_RESIDUAL` off the line, or a step over
:data:`~qpik.motion.line.MAX_POINT_STEP`, makes the candidate infeasible.

**The search.** ``C`` minimises the time-optimal duration of the candidate's spline (the
planner's own timing, :func:`~qpik.motion.timing.time_optimal` with the velocity, acceleration
and jerk limits, on :data:`SEARCH_GRID` intervals) by Powell's derivative-free method
(:func:`scipy.optimize.minimize`) from ``C = 0``, for at most :data:`EVALUATIONS` candidates.
The final plan is timed like the default planner's (:func:`~qpik.motion.planner.timed_path_steps`)
and kept only if it is shorter than the continuation's plan, so ``fastest_line`` is never
slower than :func:`~qpik.motion.planner.time_optimal_line`; the line is held to the IK
tolerance and the position margin is kept.

**Cost.** Each candidate is a forward pass over the path and a timing (tens of milliseconds),
so a plan takes seconds, in one piece: a loop that plans with it (``ColdStart(...,
planner=fastest_line)``) spends that long in the first cycle. It is a planner for moves planned
ahead, not for a 1 kHz loop that plans online. ``python -m experiments.redundancy_time``
measures the durations against toppra on the continuation's path, the planning time and the
executed move; what bounds the gain on the paper arm (the base joint is not redundant) is in
its module doc.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from .line import LINE_MARGIN, MAX_POINT_STEP, PLAN_RESIDUAL, JointLinePath
from .line import line_joint_path_steps as continuation_steps
from .planner import timed_path_steps
from .planning import GRID_STAGE, PlanSteps, drain
from .timing import time_optimal

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot
    from .reference import PlannedPath

__all__ = [
    "BASIS",
    "EVALUATIONS",
    "SEARCH_GRID",
    "faster_path",
    "faster_plan_steps",
    "fastest_line",
    "fastest_line_steps",
]

#: Bernstein polynomials per null-space direction (the parameters of a path)
BASIS = 4
#: most candidate paths timed by one search
EVALUATIONS = 150
#: grid intervals of the timing that judges a candidate (the final plan's is the planner's)
SEARCH_GRID = 250
#: Gauss–Newton corrections onto the line per point
CORRECTIONS = 2


def _bernstein(u: float, count: int) -> np.ndarray:
    """The ``count`` Bernstein polynomials of degree ``count − 1`` at ``u ∈ [0, 1]``."""
    k = np.arange(count)
    binom = np.array([math.comb(count - 1, i) for i in range(count)], dtype=float)
    return binom * u**k * (1.0 - u) ** (count - 1 - k)


class _Paths:
    """The candidate paths of one line (module doc) and their durations."""

    def __init__(self, robot: Robot, path: JointLinePath, limits: Any, basis: int) -> None:
        self.robot, self.limits, self.basis = robot, limits, basis
        self.length = path.length
        self.q0 = path.q_path[0].copy()
        self.points = path.q_path.shape[0] - 1
        u = np.linspace(0.0, 1.0, self.points + 1)
        self.line = path.p0 + (u * path.length)[:, None] * path.direction
        self.weights = np.array(
            [_bernstein((k + 0.5) / self.points, basis) for k in range(self.points)]
        )
        half = 0.5 * (limits.q_max - limits.q_min)
        margin = np.minimum(LINE_MARGIN, 0.5 * half)
        self.lo, self.hi = limits.q_min + margin, limits.q_max - margin
        self.evaluations = 0

    def path(self, params: np.ndarray) -> np.ndarray | None:
        """The joint path (points + 1, n) of the parameters (flat ``C``), or None."""
        robot, n = self.robot, self.q0.shape[0]
        coef = np.asarray(params, dtype=float).reshape(-1, self.basis)
        q = self.q0.copy()
        out = np.empty((self.points + 1, n))
        out[0] = q
        previous = None
        for k in range(1, self.points + 1):
            x, jac = robot.position_and_jacobian(q)
            u, sv, vt = np.linalg.svd(jac)
            null = vt[3:].T
            if previous is not None:
                null = null * np.where(np.sum(null * previous, axis=0) < 0.0, -1.0, 1.0)
            previous = null
            target = self.line[k]
            step = vt[:3].T @ ((u.T @ (target - x)) / sv)  # J⁺ e from the SVD
            q_new = q + step + null @ (coef @ self.weights[k - 1]) / self.points
            for _ in range(CORRECTIONS):  # Gauss–Newton: J⁺ e = Jᵀ (J Jᵀ)⁻¹ e
                x, jac = robot.position_and_jacobian(q_new)
                q_new = q_new + jac.T @ np.linalg.solve(jac @ jac.T, target - x)
            q_new = np.clip(q_new, self.lo, self.hi)
            if (
                float(np.linalg.norm(robot.position(q_new) - target)) > PLAN_RESIDUAL
                or float(np.max(np.abs(q_new - q))) > MAX_POINT_STEP
            ):
                return None
            out[k] = q = q_new
        return out

    def duration(self, params: np.ndarray) -> float:
        """Time-optimal duration [s] of the parameters' path (inf when infeasible)."""
        from scipy.interpolate import CubicSpline

        self.evaluations += 1
        q_path = self.path(params)
        if q_path is None:
            return math.inf
        lim = self.limits
        spline = CubicSpline(np.linspace(0.0, self.length, q_path.shape[0]), q_path)
        plan = time_optimal(
            spline, self.length, lim.v_max, lim.a_max, j_max=lim.j_max, grid=SEARCH_GRID
        )
        return float(plan.duration)


def faster_path(
    robot: Robot,
    path: JointLinePath,
    *,
    limits: Any,
    basis: int = BASIS,
    evaluations: int = EVALUATIONS,
) -> tuple[JointLinePath, int]:
    """The joint path of the line ``path`` moved through the null space to a shorter
    time-optimal duration (module doc) and the number of candidates timed; ``path`` itself
    when none is shorter, when the arm has no redundancy for a position, or for an
    infeasible path or one of zero length."""
    from scipy.optimize import minimize

    n = path.q_path.shape[1]
    if not path.feasible or path.length == 0.0 or path.q_path.shape[0] < 3 or n <= 3:
        return path, 0
    paths = _Paths(robot, path, limits, int(basis))
    start = np.zeros((n - 3) * int(basis))
    base = paths.duration(start)
    found = minimize(
        paths.duration, start, method="Powell",
        options={"maxfev": int(evaluations), "xtol": 1e-2, "ftol": 1e-4},
    )  # fmt: skip
    if not np.isfinite(found.fun) or found.fun >= base:
        return path, paths.evaluations
    q_path = paths.path(found.x)
    if q_path is None:  # pragma: no cover - the minimiser returns a point it evaluated
        return path, paths.evaluations
    residual = max(
        float(np.linalg.norm(robot.position(q) - p))
        for q, p in zip(q_path, paths.line, strict=True)
    )
    return dataclasses.replace(path, q_path=q_path, ik_residual=residual), paths.evaluations


def faster_plan_steps(
    robot: Robot,
    start: JointLinePath,
    *,
    limits: Any,
    speed_fraction: float,
    min_duration: float,
    basis: int = BASIS,
    evaluations: int = EVALUATIONS,
) -> PlanSteps[tuple[JointLinePath, PlannedPath, int]]:
    """``(path, plan, candidates)``: the plan of the joint path ``start`` or, when shorter, of
    the path :func:`faster_path` finds from it (module doc), in pieces; ``candidates`` the
    paths the search timed."""
    options = dict(limits=limits, speed_fraction=speed_fraction, min_duration=min_duration)
    plan = yield from timed_path_steps(start, **options)
    yield GRID_STAGE
    path, count = faster_path(robot, start, limits=limits, basis=basis, evaluations=evaluations)
    if path is not start:
        faster = yield from timed_path_steps(path, **options)
        if faster.duration < plan.duration:
            return path, faster, count
    return start, plan, count


def fastest_line_steps(
    robot: Robot,
    q: np.ndarray,
    x_target: np.ndarray,
    *,
    limits: Any,
    **options: Any,
) -> PlanSteps[PlannedPath]:
    """:func:`fastest_line` in pieces (:mod:`qpik.motion.planning`): the continuation and the
    timings are pieces of bounded work; the search is one long piece (module doc).
    ``options``: those of :func:`faster_plan_steps`."""
    start = yield from continuation_steps(robot, q, x_target, limits=limits)
    path, plan, count = yield from faster_plan_steps(robot, start, limits=limits, **options)
    kept = "null space" if path is not start else "continuation"
    facts = {**plan.facts, "path_search": kept, "path_candidates": count}
    return dataclasses.replace(plan, facts=facts)


class _IncrementalPlanner:
    """A planner (:data:`~qpik.motion.reference.LinePlanner`) with its incremental form as the
    ``steps`` attribute (what :class:`~qpik.motion.online.ColdStart` runs over cycles)."""

    def __init__(self, steps: Callable[..., PlanSteps[PlannedPath]], **options: Any) -> None:
        self.steps: Callable[..., PlanSteps[PlannedPath]] = (
            functools.partial(steps, **options) if options else steps
        )
        self._plan = steps

    def __call__(self, robot: Robot, q: np.ndarray, x_target: np.ndarray, **kw: Any) -> Any:
        return drain(self.steps(robot, q, x_target, **kw))

    def configured(self, **options: Any) -> _IncrementalPlanner:
        """The same planner with keyword ``options`` set (e.g. ``basis``, ``evaluations``),
        still incremental: ``ColdStart(ctrl, x, planner=fastest_line.configured(...))``."""
        return _IncrementalPlanner(self._plan, **options)


#: ``fastest_line(robot, q, x_target, *, limits, speed_fraction, min_duration, basis=4,
#: evaluations=150) -> PlannedPath``: the straight line ``x(q) → x_target`` on the joint path of
#: shortest time-optimal duration found through the null space (module doc), timed as by
#: :func:`~qpik.motion.planner.time_optimal_line`. A :data:`~qpik.motion.reference.LinePlanner`.
fastest_line = _IncrementalPlanner(fastest_line_steps)
