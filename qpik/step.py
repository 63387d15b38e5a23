r"""What one control step returns: :class:`StepStatus`, :class:`StepResult`, and the helpers that
decide them (the fallback's uniform scaling into the box, the first-order progress ratio).

Unreachable commands
--------------------
A step is flagged when no joint motion can serve its (first-level) task command, to first
order, within the position limits (:func:`task_progress_ratio`): the commanded direction ``u``
is (nearly) orthogonal to ``J P`` where ``P`` frees every joint not pressed against a position
limit. That is the first-order optimality condition of ``min ‖x_d − x(q)‖`` over the joint
range, so in the closed loop (``u = K (x_d − x̂)``) the flag comes up when the arm has
converged to the closest reachable point of a target it cannot reach (stretched toward it, or
blocked by a position limit) — or is stuck on a singular saddle (fully stretched with the target
on its axis, ``k = 0``). The command stays finite and inside the box; only the status changes.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from .bounds import JointBox
from .compiled.qp_kernels import (  # the tolerances and the status rule live with the kernels
    ACTIVE_TOL,
    BOX_VIOLATION_TOL,
    PRESSED_TOL,
    STATUS_BOUND_LIMITED,
    STATUS_UNREACHABLE,
    UNREACHABLE_RATIO,
    progress_ratio,
    status_code,
)
from .robots.limits import JointLimits

__all__ = [
    "ACTIVE_TOL",
    "BOX_VIOLATION_TOL",
    "PRESSED_TOL",
    "UNREACHABLE_RATIO",
    "LevelReport",
    "StepResult",
    "StepStatus",
    "scale_into_box",
    "step_status",
    "task_progress_ratio",
]


class StepStatus(Enum):
    """Outcome of one control step (none of them is an error)."""

    OPTIMAL = "optimal"  #: QP solved, no joint bound active, task not scaled
    BOUND_LIMITED = "bound_limited"  #: QP solved with a joint bound active or task scaled
    #: a solver failed; a substitute inside the box was used: the closed form scaled into the
    #: box, or (strict levels, a lower stage failed) the last solved stage's solution.
    #: ``message`` says which.
    FALLBACK = "fallback"
    #: solved (no fallback), but the task command is not achievable from here to first order
    #: within the position limits (module doc); takes precedence over BOUND_LIMITED/OPTIMAL
    UNREACHABLE = "unreachable"
    #: solved, with relaxable rows (collision rows, :mod:`qpik.limits.relax`) relaxed by the
    #: smallest violation the joint box allows (``relaxation`` says how much); takes
    #: precedence over UNREACHABLE/BOUND_LIMITED/OPTIMAL, FALLBACK over it
    RELAXED = "relaxed"


@dataclass(frozen=True)
class LevelReport:
    """How well one priority level was served by the step's command ``v``.

    Attributes
    ----------
    achieved : (m,) array
        Weighted task velocity ``W^{1/2} J v`` of the level's stacked rows.
    commanded : (m,) array
        Weighted command ``W^{1/2} (u + s u_s)`` (``s`` the step's scale on the first level).
    residual : float
        ``‖achieved − commanded‖``, in the units of the rows (m/s, rad/s, ...).
    """

    achieved: np.ndarray
    commanded: np.ndarray
    residual: float


@dataclass(frozen=True)
class StepResult:
    """Result of one control step.

    Attributes
    ----------
    v : (n,) array
        Joint-velocity command [rad/s], finite and inside ``box``.
    status : StepStatus
    box : JointBox
        The joint box of this step.
    active : (n,) bool array
        Joints at a box edge.
    scale : float
        Task-scaling variable ``s`` in ``[0, 1]`` (1 when no scalable feed-forward is used).
    x : (3,) array
        End-effector position at ``q`` [m].
    w : float
        Manipulability at ``q`` [m³].
    solve_time : float
        Wall time of the whole step [s].
    message : str
        Solver message when the fallback was used.
    unreachable : bool
        The task command is not achievable to first order within the position limits (module
        doc). Also set on FALLBACK steps, whose status does not show it.
    levels : tuple of LevelReport
        One report per priority level of a ``tasks=`` step, first (highest) level first; empty
        for the ``u`` form.
    levels_solved : int
        Number of levels whose stage was solved (or left no freedom to solve) before a solver
        failure; ``len(levels)`` when none failed, 0 when the closed-form fallback was used.
    relaxation : float
        The largest relaxation of a relaxable row [row units, m/s for collision rows]; 0
        when none was relaxed (status ``RELAXED``).
    """

    v: np.ndarray
    status: StepStatus
    box: JointBox
    active: np.ndarray
    scale: float
    x: np.ndarray
    w: float
    solve_time: float
    message: str = ""
    unreachable: bool = False
    levels: tuple[LevelReport, ...] = ()
    levels_solved: int = 0
    relaxation: float = 0.0


def scale_into_box(v: np.ndarray, box: JointBox) -> np.ndarray:
    """``c + α (v − c)``, ``c`` the box point nearest 0, ``α ∈ [0, 1]`` largest that fits.

    A non-finite ``v`` gives ``c`` (brake toward rest as fast as the box allows).
    """
    c = box.clip(np.zeros_like(v))
    if not np.all(np.isfinite(v)):
        return c
    d = v - c
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(d > 0, (box.hi - c) / d, np.where(d < 0, (box.lo - c) / d, np.inf))
    alpha = float(min(1.0, np.min(room))) if room.size else 1.0
    return box.clip(c + max(alpha, 0.0) * d)


def task_progress_ratio(
    jac: np.ndarray,
    u: np.ndarray,
    q: np.ndarray,
    limits: JointLimits,
    dt: float,
) -> float:
    r"""How much of the task command ``u`` the joints can serve, to first order, in ``[0, 1]``.

    .. math::

        \rho = \frac{\|P\,J^T u\|}{\|J\|_F\,\|u\|},

    ``P`` zeroing the joints pressed against a position limit in the direction ``Jᵀu`` asks for
    (within ``min(a_max dt², PRESSED_TOL)`` of ``q_max`` and ``(Jᵀu)_i > 0``, or of ``q_min``
    and ``< 0``; beyond a limit counts as pressed). The braking bound lets a joint pushed
    outward land on its limit exactly (to rounding), so the margin only absorbs rounding and
    slow final approaches. ``ρ = 1`` for ``u = 0``; ``ρ = 0`` when
    ``J = 0``. ``ρ`` is the cosine-like measure of the best first-order descent of
    ``‖u − J v‖`` over the free joints; ``ρ → 0`` at a stationary point of the task error.
    Computed by :func:`qpik.compiled.qp_kernels.progress_ratio`.
    """
    margin = np.minimum(limits.a_max * dt * dt, PRESSED_TOL)
    return progress_ratio(jac, u, q, limits.q_min, limits.q_max, margin)


def step_status(fallback: bool, unreachable: bool, active: np.ndarray, scale: float) -> StepStatus:
    """The status of a solved step, by precedence FALLBACK > UNREACHABLE > BOUND_LIMITED
    (:func:`qpik.compiled.qp_kernels.status_code`, the rule the compiled path runs)."""
    if fallback:
        return StepStatus.FALLBACK
    code = status_code(bool(unreachable), bool(active.any()), float(scale))
    if code == STATUS_UNREACHABLE:
        return StepStatus.UNREACHABLE
    return StepStatus.BOUND_LIMITED if code == STATUS_BOUND_LIMITED else StepStatus.OPTIMAL
