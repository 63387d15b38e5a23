r"""The cold start's outcome, and the paper's static cold start (an IK computation, not a motion).

At the static time ``t = 0`` iterate

.. math::

    q_{i+1} = q_i + J_\lambda e_i + (I - J_\lambda J)\,k\,\nabla w(q_i), \qquad
    e_i = x_{start} - x(q_i),

until :math:`\|e_i\| < \varepsilon` (0.1 mm) or ``max_iterations`` (20) updates, a hard cap that
returns :attr:`ColdStartStatus.ITERATION_CAPPED` (docs/design.md §6). :class:`ColdStartResult`
is also the outcome of a motion cold start (:func:`motion_result`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import check_scalar, check_vector
from ..dls import dls_unchecked
from ..errors import InvalidInputError
from .step import MotionStatus

if TYPE_CHECKING:  # pragma: no cover
    from ..robots import Robot
    from .online import ColdStart

__all__ = [
    "ColdStartResult",
    "ColdStartStatus",
    "cold_start_info",
    "motion_result",
    "static_cold_start",
]


class ColdStartStatus(Enum):
    """How a cold start ended (none is an exception)."""

    CONVERGED = "converged"  #: ``‖e‖ < ε``
    ITERATION_CAPPED = "iteration_capped"  #: static mode hit ``max_iterations``
    TIME_CAPPED = "time_capped"  #: motion mode hit its time cap
    #: motion mode: the straight line cannot be held within the position limits (or through a
    #: singularity, or within ``time_cap``); a bounded joint-space move was executed instead
    LINE_INFEASIBLE = "line_infeasible"


@dataclass(frozen=True)
class ColdStartResult:
    """Outcome of a cold start.

    Attributes
    ----------
    mode : {"static", "motion"}
    status : ColdStartStatus
    iterations : int
        Static: DLS updates applied. Motion: control steps executed.
    errors : (iterations + 1,) array
        ``‖x_start − x‖`` [m] before each update and after the last one (static: of ``x(q_i)``;
        motion: of the end effector at each sample).
    q_star : (n,) array
        Final joint position [rad] (motion: the one at the handover).
    w_before, w_after : float
        Manipulability at ``q_home`` and at ``q_star`` [m³].
    duration : float
        Simulated time of the move [s] (0 for static).
    compute_time : float
        Wall time [s].
    info : dict
        Planning facts (segment duration, Cartesian limits, ...).
    q_history : (iterations + 1, n) array or None
        Static mode: the iterates ``q_0 = q_home, ..., q_m = q*`` [rad]. Motion mode
        (:func:`cold_start`): the joint position at each sample [rad].
    v_history : (iterations, n) array or None
        Motion mode (:func:`cold_start`): the command of each step [rad/s].
    """

    mode: str
    status: ColdStartStatus
    iterations: int
    errors: np.ndarray
    q_star: np.ndarray
    w_before: float
    w_after: float
    duration: float
    compute_time: float
    info: dict[str, Any] = field(default_factory=dict)
    q_history: np.ndarray | None = None
    v_history: np.ndarray | None = None

    @property
    def converged(self) -> bool:
        """True if the final error is below the tolerance."""
        return self.status is ColdStartStatus.CONVERGED

    @property
    def final_error(self) -> float:
        """Last entry of :attr:`errors` [m]."""
        return float(self.errors[-1])


# ------------------------------------------------------------------------- static mode
def static_cold_start(
    robot: Robot,
    q_home: object,
    x_start: object,
    *,
    damping: float = 0.01,
    nullspace_gain: float = 0.05,
    tolerance: float = 1e-4,
    max_iterations: int = 20,
) -> ColdStartResult:
    """The paper's static cold start (module doc).

    Parameters
    ----------
    robot : Robot
        Any :class:`~qpik.robots.Robot`.
    q_home : (n,) array
        Start configuration [rad].
    x_start : (3,) array
        Target: the trajectory's start [m].
    damping : float
        ``λ`` [m].
    nullspace_gain : float
        ``k`` [rad per (m³/rad)] per iteration.
    tolerance : float
        ``ε`` [m].
    max_iterations : int
        Hard cap on the updates (>= 1).
    """
    t0 = time.perf_counter()
    q = robot.check_q(q_home, "q_home")
    x_t = check_vector("x_start", x_start, 3)
    lam = check_scalar("damping", damping, low=0.0)
    k = check_scalar("nullspace_gain", nullspace_gain, low=0.0)
    tol = check_scalar("tolerance", tolerance, low=0.0, low_open=True)
    if int(max_iterations) != max_iterations or max_iterations < 1:
        raise InvalidInputError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
    w_before = robot.manipulability(q)
    errors = []
    history = [q]
    iterations = 0
    while True:
        x, jac, _, grad = robot.kinematics(q)
        e = x_t - x
        errors.append(float(np.linalg.norm(e)))
        if errors[-1] < tol or iterations >= max_iterations:
            break
        q = q + dls_unchecked(jac, e, lam, k * grad)
        history.append(q)
        iterations += 1
    status = ColdStartStatus.CONVERGED if errors[-1] < tol else ColdStartStatus.ITERATION_CAPPED
    lim = robot.limits
    info = {"within_position_limits": bool(np.all((q >= lim.q_min) & (q <= lim.q_max)))}
    return ColdStartResult(
        "static",
        status,
        iterations,
        np.asarray(errors),
        q,
        w_before,
        robot.manipulability(q),
        0.0,
        time.perf_counter() - t0,
        info,
        q_history=np.array(history),
    )


def motion_result(
    motion: ColdStart, errors: list[float], q_final: np.ndarray, compute_time: float, **kw: Any
) -> ColdStartResult:
    """The :class:`ColdStartResult` of a finished move of ``motion`` (a :class:`ColdStart`).

    ``errors`` [m] holds ``‖x_start − x‖`` at each sample of the move, ``q_final`` [rad] is the
    joint position at the handover; ``kw`` sets ``q_history``, ``v_history``.
    """
    q_home = motion.q_home if motion.q_home is not None else q_final
    status = {
        MotionStatus.CONVERGED: ColdStartStatus.CONVERGED,
        MotionStatus.LINE_INFEASIBLE: ColdStartStatus.LINE_INFEASIBLE,
    }.get(motion.status, ColdStartStatus.TIME_CAPPED)
    steps = len(errors) - 1
    return ColdStartResult(
        "motion",
        status,
        steps,
        np.asarray(errors, dtype=float),
        np.asarray(q_final, dtype=float).copy(),
        motion.robot.manipulability(q_home),
        motion.robot.manipulability(q_final),
        steps * motion.dt,
        compute_time,
        motion.info(),
        **kw,
    )


def cold_start_info(result: ColdStartResult) -> dict[str, Any]:
    """The facts of a cold start for :attr:`SimLog.info`."""
    return {
        "cold_start_mode": result.mode,
        "cold_start_status": result.status.value,
        "cold_start_iterations": result.iterations,
        "cold_start_final_error": result.final_error,
        "w_before": result.w_before,
        "w_after": result.w_after,
        **result.info,
    }
