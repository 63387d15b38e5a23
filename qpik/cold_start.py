r"""Cold start: from an arbitrary pose ``q_home`` to the trajectory's start (docs/design.md §6).

Two modes.

``static`` — the paper's procedure, reproduced. At the static time ``t = 0`` iterate

.. math::

    q_{i+1} = q_i + J_\lambda e_i + (I - J_\lambda J)\,k\,\nabla w(q_i), \qquad
    e_i = x_{start} - x(q_i),

until :math:`\|e_i\| < \varepsilon` (0.1 mm) or ``max_iterations`` (20) updates, a hard cap that
returns :attr:`ColdStartStatus.ITERATION_CAPPED`. It is an IK computation, not a motion: the arm
would still have to travel from ``q_home`` to ``q*``. In SI units the paper's ``k = 0.05``
(rad per m³/rad and iteration) moves ``q`` by ~1e-5 rad per iteration on the paper arm
(``‖∇w‖ ≈ 7e-4 m³/rad``), so the reported ``w_after`` comes from the task iterations alone.

``motion`` — the product: a physically executed move under the joint box of §5, by the online
controller :class:`qpik.motion.ColdStart` (the straight line, its timing, the task scaling, the
null space, the time cap, the joint-space fallback and the handover are documented there and in
:mod:`qpik.motion.line`). :func:`cold_start` drives it on an ideal position-controlled arm
(``q ← q + v dt``, the model's ``x(q)`` as the measurement) and returns the executed motion;
a user's own loop (a real arm, a physics simulation) calls :meth:`ColdStart.step` itself.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any

import numpy as np

from ._validation import check_scalar, check_vector
from .dls import _dls
from .errors import InvalidInputError
from .motion import ColdStart, MotionPhase, MotionStatus
from .motion.line import (
    LINE_MARGIN,
    MAX_POINT_STEP,
    PLAN_RESIDUAL,
    JointLinePath,
    in_limit_ik,
    limit_aware_ik,
    line_joint_path,
    nullspace_envelope,
    smoothstep,
)

if TYPE_CHECKING:  # pragma: no cover
    from .config import ControllerConfig
    from .robots import Robot
    from .sim.scenario import ColdStartConfig

__all__ = [
    "LINE_MARGIN",
    "MAX_POINT_STEP",
    "PLAN_RESIDUAL",
    "ColdStartResult",
    "ColdStartStatus",
    "JointLinePath",
    "cold_start",
    "cold_start_info",
    "in_limit_ik",
    "limit_aware_ik",
    "line_joint_path",
    "motion_result",
    "nullspace_envelope",
    "smoothstep",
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
        q = q + _dls(jac, e, lam, k * grad)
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


# ------------------------------------------------------------------------- motion mode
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


# ----------------------------------------------------------------------- entry point
def cold_start(
    robot: Robot,
    q_home: object,
    x_start: object,
    *,
    mode: str = "motion",
    options: ColdStartConfig | None = None,
    controller_config: ControllerConfig | None = None,
    gain: float = 50.0,
) -> ColdStartResult:
    """Cold start from ``q_home`` [rad] to ``x_start`` [m] (module doc).

    ``static`` runs the paper's iterations. ``motion`` runs :class:`qpik.motion.ColdStart`
    (``options``' motion fields, feedback gain ``gain`` [1/s], the QP of ``controller_config``
    with ``options.scale_weight``) from rest at ``q_home`` on an ideal position-controlled arm,
    ``q_{k+1} = q_k + v_k dt``, measured by the model ``x(q_k)``, until the handover. The result
    carries the executed joint positions and commands (``q_history``, ``v_history``). Use
    :func:`qpik.sim.simulate.simulate` for a whole scenario with actuator lag and sensor noise.
    """
    from .sim.scenario import ColdStartConfig

    opts = ColdStartConfig() if options is None else options
    if mode not in ("static", "motion"):
        raise InvalidInputError(f"mode must be 'static' or 'motion', got {mode!r}")
    q0 = robot.check_q(q_home, "q_home")
    xs = check_vector("x_start", x_start, 3)
    if mode == "static":
        return static_cold_start(
            robot,
            q0,
            xs,
            damping=opts.static_damping,
            nullspace_gain=opts.static_nullspace_gain,
            tolerance=opts.tolerance,
            max_iterations=opts.max_iterations,
        )
    from .config import ControllerConfig
    from .controller import QPController

    cfg = ControllerConfig() if controller_config is None else controller_config
    cfg = cfg.model_copy(update={"scale_weight": opts.scale_weight})
    t0 = time.perf_counter()
    motion = ColdStart.from_config(QPController(robot, cfg), xs, opts, gain=gain, q=q0)
    return run_motion(motion, q0, compute_start=t0)


def run_motion(motion: ColdStart, q_home: np.ndarray, *, compute_start: float) -> ColdStartResult:
    """Drive ``motion`` from rest at ``q_home`` with ``q ← q + v dt`` until its handover."""
    dt = motion.dt
    q = np.asarray(q_home, dtype=float).copy()
    v = np.zeros_like(q)
    a = np.zeros_like(q)
    qs, vs, errors = [q.copy()], [], []
    while True:
        out = motion.step(q, v, a_prev=a)
        errors.append(float(np.linalg.norm(motion.target - motion.robot.position(q))))
        if out.phase is not MotionPhase.COLD_START:
            break
        a = (out.v - v) / dt
        v = out.v
        q = q + v * dt
        qs.append(q.copy())
        vs.append(v.copy())
    n = q.shape[0]
    return motion_result(
        motion,
        errors,
        q,
        time.perf_counter() - compute_start,
        q_history=np.array(qs),
        v_history=np.array(vs).reshape(-1, n),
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
