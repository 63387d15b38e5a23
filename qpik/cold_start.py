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

``motion`` — the product: a physically executed move under the joint box of §5.

* Path: the straight segment ``x(q_home) → x_start`` with a *path-velocity profile*
  (:func:`plan_transition`, :class:`LinePath`). The joint path ``q(s)`` comes from a
  limit-aware IK continuation (:func:`limit_aware_ik`, joint clamping ``LINE_MARGIN`` inside the
  position limits) at ``points`` + 1 points, each seeded with the previous one, and a cubic
  spline through them. The slowness ``w(s) = max_i |q_i'(s)| / (η v_max,i)`` [s/m] (``η`` =
  ``speed_fraction``) is the inverse of the Cartesian speed the joint velocity limits allow at
  ``s``; smoothed from above, its normalised integral ``φ(s)`` follows a minimum-jerk shape in
  time, so the speed ``ṡ ∝ 1/w(s)`` drops only where the arm is slow (near the base axis, a
  folded elbow) instead of timing the whole segment from its slowest point (the previous
  one-speed timing, ``info["uniform_timing_duration"]``). ``T`` is the shortest uniform time
  scaling for which the planned joint velocity, acceleration and jerk (chain rule through
  ``q(s)``, including the curvature terms) stay within ``η`` of the limits.
* Feasibility: the line is *infeasible* (:attr:`ColdStartStatus.LINE_INFEASIBLE`,
  ``info["line_infeasible_reason"]``) when a point of the continuation cannot be reached inside
  the position limits (residual > ``PLAN_RESIDUAL``), or the joint path jumps by more than
  ``MAX_POINT_STEP`` between neighbouring points (a singularity on the line). The paper arm's
  workspace is a ball, so every segment stays in it; what fails is the branch the arm is on:
  holding the line would need a joint beyond ``±π``. Then, and only then, the documented
  fallback runs: a minimum-jerk *joint-space* move (``η`` of the velocity, acceleration and jerk
  limits, rest to rest, inside the position box) to an in-limit IK solution of ``x_start``
  (:func:`in_limit_ik`); the end effector leaves the line, and the status says so.
* Control: at each step ``u = K (x_d(τ) − x̂)`` and the feed-forward ``u_s = ẋ_d(τ)`` enter the
  QP as its *scalable* part, ``½‖J v − u − s u_s‖² + ½λ²‖v − z‖² + ½μ‖u_s‖²(1 − s)²``, so that
  when the box saturates the QP slows the motion down along the line (``s < 1``) instead of
  leaving it. The path clock advances by the achieved scale, ``τ ← τ + s dt`` (a time scaling
  of the same path: ``x_d(t) = p(τ(t))``, ``ẋ_d = s p'(τ)``).
* Null space: ``z = k ρ(τ/T) ∇w(q)`` raises the manipulability during the move; the envelope
  ``ρ`` rises smoothly over the first 20 % of the segment and (``handover = "smooth"``) falls
  back to zero over the last 20 %, so the secondary motion starts and ends at rest.
* Handover: when the path is done and ``‖x_start − x̂‖ < ε`` (or at the time cap
  ``min(time_cap, CAP_FACTOR T + CAP_SLACK)``, i.e. the hard ``time_cap`` or three times the
  planned duration plus 1 s, status :attr:`ColdStartStatus.TIME_CAPPED`) tracking starts from
  the current state, so the joint velocity is continuous and its change bounded by
  ``a_max dt`` (the box). The trajectory clock ramps in from rest
  (:class:`~qpik.trajectory.TimeWarp`). After a time cap the tracking controller takes over from
  wherever the arm is: still inside the joint box, but no longer on the segment. The plan's
  duration is known up front (``info["planned_duration_exceeds_cap"]``). ``λ`` and ``k`` move from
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
from .trajectory import TrajectorySample, minimum_jerk, minimum_jerk_duration

if TYPE_CHECKING:  # pragma: no cover
    from .config import ControllerConfig
    from .robots import DHChain
    from .sim.log import SimLog
    from .sim.scenario import ColdStartConfig
    from .sim.simulate import ClosedLoop

ENVELOPE_SHARE = 0.2  # share of the segment over which the null-space gain ramps in and out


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
#: planning keeps the joint path this far inside the position limits [rad] (the QP's box then
#: still has room for the feedback and the null-space motion)
LINE_MARGIN = 0.05
#: largest joint step between two neighbouring planning points [rad] of a followable line; a
#: larger one means the continuation jumped branches (the line passes through a singularity)
MAX_POINT_STEP = 0.5
#: a planning point whose limit-aware IK residual exceeds this is off the reachable set [m]
PLAN_RESIDUAL = 1e-6
#: the motion is cut at ``min(time_cap, CAP_FACTOR T + CAP_SLACK)`` [1], [s]
CAP_FACTOR, CAP_SLACK = 3.0, 1.0


def limit_aware_ik(
    robot: DHChain,
    x_target: object,
    q0: object,
    *,
    limits: Any = None,
    damping: float = 1e-2,
    nullspace_gain: float = 0.0,
    tolerance: float = 1e-9,
    max_iterations: int = 100,
    margin: float = 0.0,
) -> tuple[np.ndarray, float, int]:
    r"""DLS IK of a position inside the joint position limits: ``(q, ‖e‖ [m], iterations)``.

    The paper's iteration ``q ← q + J_λ e + (I − J_λ J) k ∇w`` with *joint clamping*: a joint
    whose update would leave the box ``[q_min + margin, q_max − margin]`` (widened to contain
    ``q0``) is set onto the box face, its motion is removed from ``e``, and the remaining joints
    are solved again without it (repeated until no joint leaves the box). Every iterate stays
    inside the box, so the result is inside the position limits whenever ``q0`` is. With no
    clamping it is exactly the paper's (and :func:`static_cold_start`'s) iteration.
    """
    lim = robot.limits if limits is None else limits
    q = np.asarray(q0, dtype=float).copy()
    half = 0.5 * (lim.q_max - lim.q_min)
    m = np.minimum(margin, 0.5 * half)
    lo = np.minimum(lim.q_min + m, q)
    hi = np.maximum(lim.q_max - m, q)
    x_t = np.asarray(x_target, dtype=float)
    err = math.inf
    it = 0
    while True:
        if nullspace_gain > 0.0:
            x, jac, _, grad = robot.kinematics(q)
            z = nullspace_gain * grad
        else:
            x, jac = robot.position_and_jacobian(q)
            z = np.zeros(robot.n)
        e = x_t - x
        err = float(np.linalg.norm(e))
        if err < tolerance or it >= max_iterations:
            break
        free = np.ones(robot.n, dtype=bool)
        dq = np.zeros(robot.n)
        while free.any():
            dq_free = _dls(jac[:, free], e - jac[:, ~free] @ dq[~free], damping, z[free])
            trial = q.copy()
            trial[free] += dq_free
            out = free & ((trial < lo) | (trial > hi))
            if not out.any():
                dq[free] = dq_free
                break
            dq[out] = np.clip(trial[out], lo[out], hi[out]) - q[out]
            free &= ~out
        q = np.clip(q + dq, lo, hi)
        it += 1
    return q, err, it


def in_limit_ik(
    robot: DHChain,
    x_target: object,
    q_ref: np.ndarray,
    *,
    limits: Any = None,
    seeds: list[np.ndarray] | tuple[np.ndarray, ...] = (),
    margin: float = 0.0,
    tolerance: float = 1e-4,
    max_iterations: int = 500,
    **kw: Any,
) -> tuple[np.ndarray, float]:
    """An IK solution of ``x_target`` inside the position limits, near ``q_ref``: ``(q, ‖e‖)``.

    :func:`limit_aware_ik` (``kw``: its ``damping``, ``nullspace_gain``) from ``q_ref`` first;
    if that does not reach ``tolerance`` [m] (joint clamping can stall a local method), also
    from ``seeds``, from zero and from ``q_ref`` with the base joint turned by ±π (the other
    shoulder branch). The first seed that converges wins (so ``q_ref``'s own solution when it
    exists); if none does, the smallest residual.
    """
    lim = robot.limits if limits is None else limits
    q_ref = np.asarray(q_ref, dtype=float)
    flips = []
    for sign in (1.0, -1.0):
        f = q_ref.copy()
        f[0] += sign * np.pi
        if lim.q_min[0] <= f[0] <= lim.q_max[0]:
            flips.append(f)
    best: tuple[float, np.ndarray] = (math.inf, q_ref)
    for seed in [q_ref, *seeds, np.clip(np.zeros_like(q_ref), lim.q_min, lim.q_max), *flips]:
        q, err, _ = limit_aware_ik(
            robot,
            x_target,
            seed,
            limits=lim,
            tolerance=min(tolerance, 1e-9),
            max_iterations=max_iterations,
            margin=margin,
            **kw,
        )
        q = np.clip(q, lim.q_min, lim.q_max)
        if err < best[0]:
            best = (err, q)
        if err < tolerance:
            break
    return best[1], best[0]


class LinePath:
    """The straight segment ``p0 → p1`` with a path-velocity profile (:func:`plan_transition`).

    The arc length ``s(t)`` follows ``φ(s(t)) = σ(t/T)``, ``σ`` the minimum-jerk shape and
    ``φ(s) = ∫₀ˢ w / ∫₀ᴸ w`` the normalised *slowness* integral, ``w(s)`` [s/m] the smoothed
    inverse of the Cartesian speed the joint velocity limits allow at ``s``. The speed
    ``ṡ = Φ σ̇ / (T w(s))`` (``Φ = ∫₀ᴸ w``) is therefore low only where the arm is slow
    (near a singularity), not along the whole segment.
    """

    def __init__(
        self, p0: np.ndarray, p1: np.ndarray, duration: float, s: np.ndarray, w: np.ndarray
    ) -> None:
        self.p0 = np.asarray(p0, dtype=float)
        self.p1 = np.asarray(p1, dtype=float)
        self.duration = float(duration)
        length = float(np.linalg.norm(self.p1 - self.p0))
        self.direction = (self.p1 - self.p0) / length if length > 0 else np.zeros(3)
        self._s = s
        self._w = w
        cum = np.concatenate(([0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(s))))
        self.slowness_integral = float(cum[-1])  #: Φ [s]
        self._phi = cum / cum[-1] if cum[-1] > 0 else np.linspace(0.0, 1.0, s.size)

    def arc(self, t: float) -> tuple[float, float]:
        """``(s, ṡ)`` [m], [m/s] at time ``t`` [s] (at rest outside ``[0, T]``)."""
        T = self.duration
        sig, dsig, _ = minimum_jerk(t / T)
        s = float(np.interp(sig, self._phi, self._s))
        w = float(np.interp(s, self._s, self._w))
        return s, self.slowness_integral * dsig / (T * w) if dsig > 0 else 0.0

    def sample(self, t: float) -> TrajectorySample:
        """Position [m] and velocity [m/s] at ``t`` [s] (acceleration by a central difference)."""
        s, v = self.arc(t)
        h = 1e-4 * self.duration
        a = (self.arc(t + h)[1] - self.arc(t - h)[1]) / (2 * h)
        d = self.direction
        return TrajectorySample(self.p0 + s * d, v * d, a * d)


@dataclass(frozen=True)
class TransitionPlan:
    """Timing of the straight transition, from the joint bounds (see :func:`plan_transition`).

    ``duration`` [s]; the peak Cartesian ``speed`` [m/s], ``acceleration`` [m/s²] and ``jerk``
    [m/s³] of the planned profile; the segment ``length`` [m]; the largest limit-aware IK
    residual of the planning points ``ik_residual`` [m]. ``feasible`` is False when the line
    cannot be held within the position limits (``reason`` says why: a point the limit-aware
    continuation cannot reach, or a branch jump at a singularity on the line). ``q_path``
    holds the planned joint path (points + 1, n) [rad]; ``slowest`` is the share ``s/L`` of the
    slowest point and ``slowest_joint`` the joint limiting it; ``uniform_duration`` is what
    the previous one-speed timing (the slowest point for the whole segment) would need [s].
    """

    segment: LinePath
    duration: float
    speed: float
    acceleration: float
    jerk: float
    length: float
    ik_residual: float
    feasible: bool = True
    reason: str = ""
    q_path: np.ndarray | None = None
    slowest: float = 0.0
    slowest_joint: int = -1
    uniform_duration: float = 0.0


def _smooth_upper(w: np.ndarray, width: int) -> np.ndarray:
    """A smooth upper bound of ``w``: a running maximum over ``±width`` samples, then two
    running means over ``±width/2`` (each mean of the dilated sequence stays ``≥ w``)."""
    from scipy.ndimage import maximum_filter1d, uniform_filter1d

    if width < 1:
        return w
    out = maximum_filter1d(w, 2 * width + 1, mode="nearest")
    half = max(1, width // 2)
    out = uniform_filter1d(out, 2 * half + 1, mode="nearest")
    return uniform_filter1d(out, 2 * half + 1, mode="nearest")


def plan_transition(
    robot: DHChain,
    q_home: np.ndarray,
    x_start: np.ndarray,
    *,
    limits: Any = None,
    damping: float = 1e-3,
    speed_fraction: float = 0.5,
    points: int = 128,
    min_duration: float = 1e-3,
) -> TransitionPlan:
    """Time-parameterise the segment ``x(q_home) → x_start`` from the joint bounds (module doc).

    ``damping`` is unused by the path-velocity profile (kept for callers of the one-speed
    timing); the joint tangent comes from the planned joint path itself.
    """
    from scipy.interpolate import CubicSpline

    del damping
    lim = robot.limits if limits is None else limits
    q0 = np.asarray(q_home, dtype=float)
    x_home = robot.position(q0)
    x_s = np.asarray(x_start, dtype=float)
    delta = x_s - x_home
    length = float(np.linalg.norm(delta))
    if length < 1e-12:
        s = np.array([0.0, 1.0])
        path = LinePath(x_home, x_s, min_duration, s, np.ones(2))
        return TransitionPlan(path, min_duration, 0.0, 0.0, 0.0, 0.0, 0.0, q_path=q0[None])
    # 1. the joint path: limit-aware IK at every point, each seeded with the previous one
    s_pts = np.linspace(0.0, length, points + 1)
    d = delta / length
    q = q0.copy()
    qs = [q0.copy()]
    residual = 0.0
    reason = ""
    for k, sk in enumerate(s_pts[1:], start=1):
        q_next, err, _ = limit_aware_ik(
            robot, x_home + sk * d, q, limits=lim, max_iterations=50, margin=LINE_MARGIN
        )
        residual = max(residual, err)
        step = float(np.max(np.abs(q_next - q)))
        if not reason and err > PLAN_RESIDUAL:
            reason = (
                f"the point at s/L = {k / points:.3g} is not reachable within the position "
                f"limits from the line's continuation (IK residual {err * 1e3:.3g} mm)"
            )
        elif not reason and step > MAX_POINT_STEP:
            reason = (
                f"the joint path jumps {step:.3g} rad between s/L = {(k - 1) / points:.3g} and "
                f"{k / points:.3g}: the line passes through a singularity"
            )
        q = q_next
        qs.append(q.copy())
    q_path = np.array(qs)
    # 2. slowness w(s) = max_i |q_i'(s)| / (η v_i) on a dense grid, smoothed from above
    eta = speed_fraction
    spline = CubicSpline(s_pts, q_path, axis=0)
    s_dense = np.linspace(0.0, length, 16 * points + 1)
    ratio = np.abs(spline(s_dense, 1)) / (eta * lim.v_max)
    w_raw = np.max(ratio, axis=1)
    k_slow = int(np.argmax(w_raw))
    w = np.maximum(_smooth_upper(w_raw, len(s_dense) // 100), 1e-9)
    unit = LinePath(x_home, x_s, 1.0, s_dense, w)
    # 3. joint velocity, acceleration, jerk of the unit-duration profile (chain rule), then
    #    the shortest uniform time scaling T that keeps them within η of the limits
    t = np.linspace(0.0, 1.0, 4001)
    arc = np.array([unit.arc(float(ti)) for ti in t])
    sv, sd = arc[:, 0], arc[:, 1]
    sdd = np.gradient(sd, t)
    sddd = np.gradient(sdd, t)
    d1, d2, d3 = spline(sv, 1), spline(sv, 2), spline(sv, 3)
    qd = d1 * sd[:, None]
    qdd = d2 * sd[:, None] ** 2 + d1 * sdd[:, None]
    qddd = d3 * sd[:, None] ** 3 + 3 * d2 * (sd * sdd)[:, None] + d1 * sddd[:, None]
    duration = max(
        float(np.max(np.max(np.abs(qd), axis=0) / (eta * lim.v_max))),
        float(np.max(np.sqrt(np.max(np.abs(qdd), axis=0) / (eta * lim.a_max)))),
        min_duration,
    )
    if lim.j_max is not None:
        duration = max(
            duration, float(np.max(np.cbrt(np.max(np.abs(qddd), axis=0) / (eta * lim.j_max))))
        )
    path = LinePath(x_home, x_s, duration, s_dense, w)
    uniform = 15.0 / 8.0 * length * float(np.max(w_raw))  # velocity term of the old timing
    return TransitionPlan(
        path,
        duration,
        float(np.max(sd)) / duration,
        float(np.max(np.abs(sdd))) / duration**2,
        float(np.max(np.abs(sddd))) / duration**3,
        length,
        residual,
        feasible=not reason,
        reason=reason,
        q_path=q_path,
        slowest=float(s_dense[k_slow] / length),
        slowest_joint=int(np.argmax(ratio[k_slow])),
        uniform_duration=uniform,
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
    reason = plan.reason
    dt = loop.dt
    errors: list[float] = []
    k0 = loop.k
    tau = 0.0
    if reason:
        status = _joint_fallback(loop, controller, x_start, options, errors, plan)
    else:
        status, tau = _follow_line(loop, controller, x_start, options, gain, seg, T, errors)
    info = {
        "segment_duration": T,
        "cartesian_speed_limit": plan.speed,
        "cartesian_accel_limit": plan.acceleration,
        "cartesian_jerk_limit": plan.jerk,
        "segment_length": plan.length,
        "planning_ik_residual": plan.ik_residual,
        "path_progress": tau / T,
        "planned_duration_exceeds_cap": T > options.time_cap,
        "uniform_timing_duration": plan.uniform_duration,
        "slowest_point": plan.slowest,
        "slowest_joint": plan.slowest_joint,
        "line_feasible": not reason,
        "line_infeasible_reason": reason,
        "fallback": "joint_space_min_jerk" if reason else "",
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


def _follow_line(
    loop: ClosedLoop,
    controller: Any,
    x_start: np.ndarray,
    options: ColdStartConfig,
    gain: float,
    seg: LinePath,
    T: float,
    errors: list[float],
) -> tuple[ColdStartStatus, float]:
    """The line under the QP with task scaling (module doc); ``(status, τ)``."""
    from .sim.log import Phase

    falls = options.handover == "smooth"
    tau = 0.0
    dt = loop.dt
    k0 = loop.k
    cap = min(options.time_cap, CAP_FACTOR * T + CAP_SLACK)
    cap_steps = math.ceil(cap / dt - 1e-9)
    while loop.k - k0 < cap_steps:
        x_hat = loop.observe()
        errors.append(float(np.linalg.norm(x_start - loop.plant.ee_position())))
        if tau >= T and np.linalg.norm(x_start - x_hat) < options.tolerance:
            return ColdStartStatus.CONVERGED, tau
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
    loop.observe()
    errors.append(float(np.linalg.norm(x_start - loop.plant.ee_position())))
    return ColdStartStatus.TIME_CAPPED, tau


def _joint_fallback(
    loop: ClosedLoop,
    controller: Any,
    x_start: np.ndarray,
    options: ColdStartConfig,
    errors: list[float],
    plan: TransitionPlan,
) -> ColdStartStatus:
    """The documented fallback of an infeasible line: a minimum-jerk joint-space move from
    the current (resting) ``q`` to a limit-aware IK solution of ``x_start``
    (:func:`limit_aware_ik`, :data:`LINE_MARGIN` inside the limits, seeded from ``q``, from
    zero and from the plan's last point; the converged one nearest ``q``), timed within
    ``speed_fraction`` of the velocity, acceleration and jerk limits. Rest to rest, inside the
    position box (a convex combination of two in-box points); the end effector leaves the line."""
    from .sim.log import Phase

    lim = controller.limits
    q0 = loop.q_cmd.copy()
    extra = [] if plan.q_path is None else [plan.q_path[-1]]
    q1, _ = in_limit_ik(loop.robot, x_start, q0, limits=lim, seeds=extra, margin=LINE_MARGIN)
    dq = q1 - q0
    eta = options.speed_fraction
    T = loop.dt
    for i, di in enumerate(np.abs(dq)):
        if di > 0.0:
            j = None if lim.j_max is None else eta * float(lim.j_max[i])
            T = max(T, minimum_jerk_duration(float(di), eta * lim.v_max[i], eta * lim.a_max[i], j))
    steps = math.ceil(T / loop.dt - 1e-9)
    dt = loop.dt
    for k in range(steps):
        loop.observe()
        errors.append(float(np.linalg.norm(x_start - loop.plant.ee_position())))
        a, b = minimum_jerk(k * dt / T)[0], minimum_jerk((k + 1) * dt / T)[0]
        loop.apply(
            (b - a) * dq / dt,
            x_ref=loop.robot.position(q0 + b * dq),
            x_target=x_start,
            phase=Phase.COLD_START,
            status="line_infeasible_joint_move",
        )
    loop.observe()
    errors.append(float(np.linalg.norm(x_start - loop.plant.ee_position())))
    return ColdStartStatus.LINE_INFEASIBLE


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
    from .sim.estimator import MeasurementEstimator
    from .sim.log import Phase
    from .sim.plant import KinematicPlant
    from .sim.simulate import ClosedLoop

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
