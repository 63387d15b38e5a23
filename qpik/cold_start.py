r"""Cold start: from an arbitrary pose ``q_home`` to the trajectory's start (DESIGN.md §6).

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

``motion`` — the product: a physically executed move under the joint box of §5.

* Path: the straight segment ``x(q_home) → x_start`` with a minimum-jerk timing of duration
  ``T`` (:class:`~qpik.trajectory.Segment`). ``T`` comes from the bounds
  (:func:`plan_transition`): along the segment (IK at ``M`` points, seeded one from the other)
  the joint velocity per unit Cartesian speed is ``r = J_λ d̂`` [rad/m]; with
  ``η`` = ``speed_fraction`` the Cartesian limits are ``v_c = η min_i v_max,i/|r_i|``,
  ``a_c = η min_i a_max,i/|r_i|`` and ``j_c = η min_i j_max,i/|r_i|`` (the worst point), and
  ``T = minimum_jerk_duration(L, v_c, a_c, j_c)``. The curvature term ``J̇ q̇`` is left to the
  margin ``η`` and to the scaling below.
* Control: at each step ``u = K (x_d(τ) − x̂)`` and the feed-forward ``u_s = ẋ_d(τ)`` enter the
  QP as its *scalable* part, ``½‖J v − u − s u_s‖² + ½λ²‖v − z‖² + ½μ‖u_s‖²(1 − s)²``, so that
  when the box saturates the QP slows the motion down along the line (``s < 1``) instead of
  leaving it. The path clock advances by the achieved scale, ``τ ← τ + s dt`` (a time scaling
  of the same path: ``x_d(t) = p(τ(t))``, ``ẋ_d = s p'(τ)``).
* Null space: ``z = k ρ(τ/T) ∇w(q)`` raises the manipulability during the move; the envelope
  ``ρ`` rises smoothly over the first 20 % of the segment and (``handover = "smooth"``) falls
  back to zero over the last 20 %, so the secondary motion starts and ends at rest.
* Handover: when the path is done and ``‖x_start − x̂‖ < ε`` (or at the hard ``time_cap``,
  status :attr:`ColdStartStatus.TIME_CAPPED`) tracking starts from the current state, so the
  joint velocity is continuous and its change bounded by ``a_max dt`` (the box). The trajectory
  clock ramps in from rest (:class:`~qpik.trajectory.TimeWarp`). After a time cap the tracking
  controller takes over from wherever the arm is: still inside the joint box, but no longer on
  the segment. The plan's duration is known up front (``info["planned_duration_exceeds_cap"]``);
  one slow point of the segment (near a singularity) slows the whole segment, since the timing
  uses the worst point. ``λ`` and ``k`` move from
  their cold-start values to the tracking controller's over ``blend_time``: smoothly
  (``"smooth"``, smoothstep) or linearly (``"linear"``, the paper's interpolation; then ``ρ``
  does not fall at the end and ``k`` is interpolated from its cold-start value).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any

import numpy as np

from ._validation import check_scalar, check_vector
from .dls import _dls
from .errors import InvalidInputError
from .simlog import Phase
from .trajectory import Segment, minimum_jerk_duration

if TYPE_CHECKING:  # pragma: no cover
    from .config import ControllerConfig
    from .robots import DHChain
    from .scenario import ColdStartConfig
    from .simlog import SimLog
    from .simulate import ClosedLoop

ENVELOPE_SHARE = 0.2  # share of the segment over which the null-space gain ramps in and out


class ColdStartStatus(Enum):
    """How a cold start ended (none is an exception)."""

    CONVERGED = "converged"  #: ``‖e‖ < ε``
    ITERATION_CAPPED = "iteration_capped"  #: static mode hit ``max_iterations``
    TIME_CAPPED = "time_capped"  #: motion mode hit ``time_cap``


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
        motion: of the true end effector at each sample).
    q_star : (n,) array
        Final joint position [rad] (motion: the commanded one at the handover).
    w_before, w_after : float
        Manipulability at ``q_home`` and at ``q_star`` [m³].
    duration : float
        Simulated time of the move [s] (0 for static).
    compute_time : float
        Wall time [s].
    info : dict
        Planning facts (segment duration, Cartesian limits, ...).
    log : SimLog or None
        The executed motion, when :func:`cold_start` ran it standalone.
    q_history : (iterations + 1, n) array or None
        Static mode: the iterates ``q_0 = q_home, ..., q_m = q*`` [rad].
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
    log: SimLog | None = None
    q_history: np.ndarray | None = None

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
    robot: DHChain,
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
    robot : DHChain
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
@dataclass(frozen=True)
class TransitionPlan:
    """Timing of the straight transition, from the joint bounds (see :func:`plan_transition`).

    ``duration`` [s], Cartesian limits ``speed`` [m/s], ``acceleration`` [m/s²], ``jerk``
    [m/s³] (``inf`` if the robot has no jerk limit), the segment ``length`` [m] and the largest
    IK residual of the planning points ``ik_residual`` [m].
    """

    segment: Segment
    duration: float
    speed: float
    acceleration: float
    jerk: float
    length: float
    ik_residual: float


def plan_transition(
    robot: DHChain,
    q_home: np.ndarray,
    x_start: np.ndarray,
    *,
    limits: Any = None,
    damping: float = 1e-3,
    speed_fraction: float = 0.5,
    points: int = 16,
    min_duration: float = 1e-3,
) -> TransitionPlan:
    """Time-parameterise the segment ``x(q_home) → x_start`` from the joint bounds (module doc)."""
    lim = robot.limits if limits is None else limits
    x_home = robot.position(q_home)
    delta = np.asarray(x_start, dtype=float) - x_home
    length = float(np.linalg.norm(delta))
    if length < 1e-12:
        seg = Segment(x_home, x_start, min_duration)
        return TransitionPlan(seg, min_duration, math.inf, math.inf, math.inf, 0.0, 0.0)
    d = delta / length
    q = np.asarray(q_home, dtype=float).copy()
    rv = ra = rj = 0.0
    residual = 0.0
    for p in x_home + np.linspace(0.0, 1.0, points + 1)[:, None] * delta:
        for _ in range(20):
            x, jac = robot.position_and_jacobian(q)
            e = p - x
            if np.linalg.norm(e) < 1e-7:
                break
            q = q + _dls(jac, e, 1e-2, np.zeros(robot.n))
        x, jac = robot.position_and_jacobian(q)
        residual = max(residual, float(np.linalg.norm(p - x)))
        r = np.abs(_dls(jac, d, damping, np.zeros(robot.n)))  # [rad/m]
        rv = max(rv, float(np.max(r / lim.v_max)))
        ra = max(ra, float(np.max(r / lim.a_max)))
        if lim.j_max is not None:
            rj = max(rj, float(np.max(r / lim.j_max)))
    eta = speed_fraction
    speed, accel = eta / rv, eta / ra
    jerk = eta / rj if rj > 0 else math.inf
    duration = minimum_jerk_duration(length, speed, accel, None if rj == 0 else jerk)
    duration = max(duration, min_duration)
    return TransitionPlan(
        Segment(x_home, x_start, duration), duration, speed, accel, jerk, length, residual
    )


def smoothstep(u: float) -> float:
    """``3u² − 2u³`` on ``u`` clipped to ``[0, 1]``."""
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


def nullspace_envelope(u: float, falls: bool) -> float:
    """``ρ(u)``, ``u = τ/T``: rise over the first 20 %, fall over the last 20 % if ``falls``."""
    rho = smoothstep(u / ENVELOPE_SHARE)
    if falls:
        rho *= smoothstep((1.0 - u) / ENVELOPE_SHARE)
    return rho


def motion_cold_start(
    loop: ClosedLoop,
    controller: Any,
    x_start: np.ndarray,
    options: ColdStartConfig,
    *,
    gain: float,
    plan: TransitionPlan | None = None,
) -> ColdStartResult:
    """Execute the bounded transition on ``loop`` (module doc); the loop is left at the handover.

    Parameters
    ----------
    loop : ClosedLoop
        Plant, estimator and log at ``q_home`` (at rest).
    controller : QPController
        Used with per-step ``damping``, ``nullspace_gain`` and ``u_scalable``.
    x_start : (3,) array
        The trajectory's start [m].
    options : ColdStartConfig
    gain : float
        Feedback gain ``K`` [1/s].
    plan : TransitionPlan, optional
        A precomputed timing (default: :func:`plan_transition` with the controller's limits).
    """
    t_wall = time.perf_counter()
    robot = loop.robot
    q_home = loop.q_cmd.copy()
    if plan is None:
        plan = plan_transition(
            robot,
            q_home,
            x_start,
            limits=controller.limits,
            damping=options.damping,
            speed_fraction=options.speed_fraction,
            min_duration=loop.dt,
        )
    seg, T = plan.segment, plan.duration
    falls = options.handover == "smooth"
    tau = 0.0
    dt = loop.dt
    errors = []
    k0 = loop.k
    cap_steps = math.ceil(options.time_cap / dt - 1e-9)
    status = ColdStartStatus.TIME_CAPPED
    while loop.k - k0 < cap_steps:
        x_hat = loop.observe()
        errors.append(float(np.linalg.norm(x_start - loop.plant.ee_position())))
        if tau >= T and np.linalg.norm(x_start - x_hat) < options.tolerance:
            status = ColdStartStatus.CONVERGED
            break
        ref = seg.sample(tau)
        u = gain * (ref.position - x_hat)
        u_s = ref.velocity if np.linalg.norm(ref.velocity) > 1e-12 else None
        k = options.nullspace_gain * nullspace_envelope(tau / T, falls)
        res = controller.step(
            loop.q_cmd,
            loop.v_prev,
            u,
            a_prev=loop.a_prev,
            u_scalable=u_s,
            damping=options.damping,
            nullspace_gain=k,
        )
        scale = res.scale if u_s is not None else 1.0
        loop.apply(
            res.v,
            x_ref=ref.position,
            x_target=x_start,
            phase=Phase.COLD_START,
            status=res.status.value,
            scale=scale,
            compute_time=res.solve_time,
        )
        tau = min(tau + scale * dt, T)
    else:
        loop.observe()
        errors.append(float(np.linalg.norm(x_start - loop.plant.ee_position())))
    info = {
        "segment_duration": T,
        "cartesian_speed_limit": plan.speed,
        "cartesian_accel_limit": plan.acceleration,
        "cartesian_jerk_limit": plan.jerk,
        "segment_length": plan.length,
        "planning_ik_residual": plan.ik_residual,
        "path_progress": tau / T,
        "planned_duration_exceeds_cap": T > options.time_cap,
    }
    return ColdStartResult(
        "motion",
        status,
        loop.k - k0,
        np.asarray(errors),
        loop.q_cmd.copy(),
        robot.manipulability(q_home),
        robot.manipulability(loop.q_cmd),
        (loop.k - k0) * dt,
        time.perf_counter() - t_wall,
        info,
    )


# ----------------------------------------------------------------------- entry point
def cold_start(
    robot: DHChain,
    q_home: object,
    x_start: object,
    *,
    mode: str = "motion",
    options: ColdStartConfig | None = None,
    controller_config: ControllerConfig | None = None,
    gain: float = 50.0,
    lag: float = 0.0,
) -> ColdStartResult:
    """Cold start from ``q_home`` [rad] to ``x_start`` [m] (module doc).

    ``static`` runs the paper's iterations. ``motion`` executes the bounded transition on a
    noise-free kinematic plant with actuator lag ``lag`` [s] and feedback gain ``gain`` [1/s]
    (use :func:`qpik.simulate.simulate` for a whole scenario with noise); the result then
    carries the executed :class:`~qpik.simlog.SimLog`.
    """
    from .scenario import ColdStartConfig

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
    from .estimator import MeasurementEstimator
    from .plant import KinematicPlant
    from .simulate import ClosedLoop

    cfg = ControllerConfig() if controller_config is None else controller_config
    cfg = cfg.model_copy(update={"scale_weight": opts.scale_weight})
    plant = KinematicPlant(robot, cfg.dt, lag=lag, noise_std=0.0)
    loop = ClosedLoop(robot, plant, MeasurementEstimator(), None, q0)
    result = motion_cold_start(loop, QPController(robot, cfg), xs, opts, gain=gain)
    log = loop.build_log(
        method="cold_start",
        x_home=robot.position(q0),
        x_start=xs,
        handover_index=loop.k,
        x_ref=xs,
        x_target=xs,
        phase=Phase.TRACKING,
    )
    return ColdStartResult(**{**result.__dict__, "log": log})
