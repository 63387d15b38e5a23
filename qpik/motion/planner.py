r"""The straight move timed time-optimally along its joint path (``docs/design.md`` §6, §11).

:func:`time_optimal_line` is the planner of :class:`~qpik.motion.online.ColdStart`
(:data:`~qpik.motion.reference.LinePlanner`):

1. the joint path ``q(s)``, ``s ∈ [0, L]``, of the segment ``x(q) → x_target``: the limit-aware
   IK continuation :func:`~qpik.motion.line.line_joint_path` and its cubic spline;
2. the time law ``s(τ)``: :func:`~qpik.motion.timing.time_optimal` on that spline under
   ``η v_max``, ``η a_max`` and, when ``limits.j_max`` is set, ``η j_max`` (the switching
   points smoothed; also when the box does not bound the jerk, ``ControllerConfig.use_jerk``
   off, so that the executed jerk stays within a known limit; ``η`` = ``speed_fraction``, 1 by
   default: the box guarantees the limits, and a margin is a lower limit);
3. the references on one clock:

.. math::

    x_d(τ) = p_0 + s(τ)\,d, \quad \dot x_d = \dot s\,d, \quad \ddot x_d = \ddot s\,d, \qquad
    q_p(τ) = q(s(τ)), \quad \dot q_p = q'(s)\,\dot s,

with ``d = (x_target − p_0)/L``. A segment of zero length ("already there") needs no timing: the
plan rests at ``p_0`` for one control period.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..compiled.jit import jit
from ..trajectory import TrajectorySample
from .line import JointLinePath, line_joint_path_steps
from .planning import GRID_STAGE, PlanSteps, drain
from .reference import PlannedPath
from .timing import time_optimal_steps

if TYPE_CHECKING:  # pragma: no cover
    from scipy.interpolate import CubicSpline

    from ..robots.protocol import Robot
    from .timing import PathTiming

#: grid intervals of the time-optimal timing (its duration converges as ``O(1/N)``: 1000 is
#: within ~0.1 % of toppra on the paper arm, ``tests/test_timing.py``)
GRID = 1000


@dataclass(frozen=True)
class LineTiming:
    """The segment ``p0 + s(τ) d`` on the time law ``timing`` (module doc).

    Attributes
    ----------
    p0 : (3,) array
        Start of the segment [m].
    direction : (3,) array
        Unit direction ``d`` [1].
    timing : PathTiming or None
        ``s(τ)`` [m] (None for a segment of zero length: at rest).
    rest_duration : float
        Duration [s] when ``timing`` is None.
    """

    p0: np.ndarray
    direction: np.ndarray
    timing: PathTiming | None
    rest_duration: float = 0.0

    @property
    def duration(self) -> float:
        """``T`` [s]."""
        return self.rest_duration if self.timing is None else float(self.timing.duration)

    def arc(self, tau: float) -> tuple[float, float, float]:
        """``(s, ṡ, s̈)`` [m, m/s, m/s²] at ``τ`` [s] (clipped to ``[0, T]``)."""
        if self.timing is None:
            return 0.0, 0.0, 0.0
        return self.timing.sample(float(tau))

    def sample(self, tau: float) -> TrajectorySample:
        """``(x_d, ẋ_d, ẍ_d)`` at ``τ`` [s]: (3,) [m], [m/s], [m/s²]."""
        s, ds, dds = self.arc(tau)
        d = self.direction
        return TrajectorySample(self.p0 + s * d, ds * d, dds * d)


@jit()
def spline_at(knots, coef, s):
    """Value and slope (n,) of the cubic with breakpoints ``knots`` (N+1,) and coefficients
    ``coef`` (N, 4, n) (highest power first) at ``s`` (:func:`spline_evaluator`)."""
    last = knots.shape[0] - 2
    i = np.searchsorted(knots, s, side="right") - 1
    i = min(max(i, 0), last)
    d = s - knots[i]
    d2 = d * d
    n = coef.shape[2]
    q, dq = np.empty(n), np.empty(n)
    for j in range(n):
        c0, c1, c2, c3 = coef[i, 0, j], coef[i, 1, j], coef[i, 2, j], coef[i, 3, j]
        q[j] = ((c3 + c2 * d) + c1 * d2) + c0 * (d2 * d)
        dq[j] = (c2 + c1 * d * 2.0) + c0 * d2 * 3.0
    return q, dq


def spline_evaluator(spline: CubicSpline) -> Callable[[float], tuple[np.ndarray, np.ndarray]]:
    r"""``s ↦ (q(s), q'(s))`` of a cubic ``spline`` at one point, as ``spline(s)`` and
    ``spline(s, 1)`` give them, bit for bit, without their per-call overhead (≈ 10 µs each).

    On the interval ``i`` holding ``s`` (the first below ``x_0``, the last above ``x_N``:
    extrapolation), with ``d = s − x_i`` and coefficients ``c_0 … c_3`` (highest first):
    :math:`q = c_3 + c_2 d + c_1 d^2 + c_0 d^3`, :math:`q' = c_2 + 2 c_1 d + 3 c_0 d^2`,
    summed in the order of scipy's ``PPoly`` evaluation (:func:`spline_at`, compiled with the
    ``fast`` extra).
    """
    knots = np.ascontiguousarray(spline.x, dtype=float)
    coef = np.ascontiguousarray(np.moveaxis(spline.c, 1, 0), dtype=float)  # (segments, 4, n)

    def evaluate(s: float) -> tuple[np.ndarray, np.ndarray]:
        return spline_at(knots, coef, float(s))

    return evaluate


def _joint_reference(line: LineTiming, spline: CubicSpline) -> Any:
    """``τ ↦ (q(s(τ)), q'(s(τ)) ṡ(τ))`` [rad], [rad/s]."""
    at = spline_evaluator(spline)

    def joint_reference(tau: float) -> tuple[np.ndarray, np.ndarray]:
        s, ds, _ = line.arc(tau)
        q, dq = at(s)
        return q, dq * ds

    return joint_reference


def _facts(
    path: JointLinePath, timing: PathTiming | None, spline: CubicSpline | None, v_max: np.ndarray
) -> dict[str, Any]:
    """Planning facts for reports: length, IK residual, the slowest point of the line (the
    lowest point of the velocity-limit curve ``min_j v_j / |q_j'(s)|``) and its joint."""
    facts: dict[str, Any] = {
        "segment_length": path.length,
        "planning_ik_residual": path.ik_residual,
    }
    if timing is None or spline is None:
        return facts
    k = int(np.argmin(timing.sdot_limit))
    slope = np.abs(spline(timing.s_grid[k], 1)) / v_max
    facts.update(
        time_scale=timing.time_scale,
        jerk_smoothing=timing.smoothing,
        planned_peak_ratios=timing.peak_ratios.tolist(),
        slowest_point=float(timing.s_grid[k] / path.length),
        slowest_joint=int(np.argmax(slope)),
        # one speed, the slowest point's, over the whole segment (velocity limits only)
        uniform_timing_duration=path.length / float(timing.sdot_limit[k]),
    )
    return facts


def time_optimal_line(robot: Robot, q: np.ndarray, x_target: np.ndarray, **kw: Any) -> PlannedPath:
    """The straight line ``x(q) → x_target``, timed time-optimally along its joint path.

    :func:`time_optimal_line_steps` run to its end in one call (``kw``: its keywords). The
    planner's ``steps`` attribute is that incremental form, which
    :class:`~qpik.motion.online.ColdStart` runs over control cycles.
    """
    return drain(time_optimal_line_steps(robot, q, x_target, **kw))


def time_optimal_line_steps(
    robot: Robot,
    q: np.ndarray,
    x_target: np.ndarray,
    *,
    limits: Any,
    speed_fraction: float,
    min_duration: float,
) -> PlanSteps[PlannedPath]:
    """:func:`time_optimal_line` in pieces of bounded work (:mod:`qpik.motion.planning`).

    Parameters
    ----------
    robot : robot
        Any object of the robot interface (``position``, ``position_and_jacobian``).
    q : (n,) array
        Joint position the line starts from [rad] (at rest).
    x_target : (3,) array
        End of the line [m].
    limits : JointLimits
        The limits the timing respects (the controller's).
    speed_fraction : float
        ``η``: share of the limits planned [1], in ``(0, 1]``.
    min_duration : float
        Duration of a zero-length move [s] (one control period).

    Returns
    -------
    PlannedPath
        ``timing`` a :class:`LineTiming`; ``joint_reference`` the planned joint path on the same
        clock (None when the segment has zero length or the line is infeasible).
    """
    path = yield from line_joint_path_steps(robot, q, x_target, limits=limits)
    return (
        yield from timed_path_steps(
            path, limits=limits, speed_fraction=speed_fraction, min_duration=min_duration
        )
    )


def timed_path_steps(
    path: JointLinePath, *, limits: Any, speed_fraction: float, min_duration: float
) -> PlanSteps[PlannedPath]:
    """The plan of the straight move along the joint path ``path``: its time-optimal timing
    (module doc, step 2) and the references on one clock (step 3), in pieces of bounded work.

    The second half of :func:`time_optimal_line_steps`, for any joint path of the line (e.g.
    one chosen through the null space, :mod:`qpik.motion.fastest`). ``limits``,
    ``speed_fraction`` and ``min_duration`` as there.
    """
    q_end = path.q_path[-1].copy()
    if path.length == 0.0 or not path.feasible:
        line = LineTiming(path.p0, path.direction, None, float(min_duration))
        return PlannedPath(
            line, path.feasible, path.reason, q_end, _facts(path, None, None, limits.v_max)
        )
    yield GRID_STAGE
    spline = path.spline()
    timing = yield from time_optimal_steps(
        spline, path.length, limits.v_max, limits.a_max, j_max=limits.j_max, grid=GRID,
        margin=speed_fraction,
    )  # fmt: skip
    line = LineTiming(path.p0, path.direction, timing)
    yield GRID_STAGE
    facts = _facts(path, timing, spline, limits.v_max)
    return PlannedPath(line, True, "", q_end, facts, _joint_reference(line, spline))


#: the incremental form of each planner that has one (:class:`~qpik.motion.online.ColdStart`
#: runs it piece by piece; any other planner is one piece)
INCREMENTAL: dict[Callable[..., PlannedPath], Callable[..., PlanSteps[PlannedPath]]] = {
    time_optimal_line: time_optimal_line_steps
}
