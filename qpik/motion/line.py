r"""The straight-line path of a cold start and its path-velocity timing (docs/design.md §6, §11).

* Path: the straight segment ``x(q_home) → x_start`` with a *path-velocity profile*
  (:func:`plan_transition`, :class:`LinePath`). The joint path ``q(s)`` comes from a
  limit-aware IK continuation (:func:`limit_aware_ik`, joint clamping ``LINE_MARGIN`` inside the
  position limits) at ``points`` + 1 points, each seeded with the previous one, and a cubic
  spline through them. The slowness ``w(s) = max_i |q_i'(s)| / (η v_max,i)`` [s/m] (``η`` =
  ``speed_fraction``) is the inverse of the Cartesian speed the joint velocity limits allow at
  ``s``; smoothed from above, its normalised integral ``φ(s)`` follows a minimum-jerk shape in
  time, so the speed ``ṡ ∝ 1/w(s)`` drops only where the arm is slow (near the base axis, a
  folded elbow) instead of timing the whole segment from its slowest point (the one-speed
  timing, ``TransitionPlan.uniform_duration``). ``T`` is the shortest uniform time scaling for
  which the planned joint velocity, acceleration and jerk (chain rule through ``q(s)``,
  including the curvature terms) stay within ``η`` of the limits.
* Feasibility: the line is *infeasible* (``TransitionPlan.feasible``, ``reason``) when a point
  of the continuation cannot be reached inside the position limits (residual >
  ``PLAN_RESIDUAL``), or the joint path jumps by more than ``MAX_POINT_STEP`` between
  neighbouring points (a singularity on the line). The paper arm's workspace is a ball, so
  every segment stays in it; what fails is the branch the arm is on: holding the line would
  need a joint beyond ``±π``. Then the documented fallback is a minimum-jerk *joint-space* move
  (:class:`JointMove`) to an in-limit IK solution of ``x_start`` (:func:`in_limit_ik`).
* Null space: ``z = k ρ(τ/T) ∇w(q)`` raises the manipulability during the move; the envelope
  ``ρ`` (:func:`nullspace_envelope`) rises smoothly over the first 20 % of the segment and
  (``falls``) falls back to zero over the last 20 %, so the secondary motion starts and ends at
  rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..dls import _dls
from ..trajectory import TrajectorySample, minimum_jerk, minimum_jerk_duration

if TYPE_CHECKING:  # pragma: no cover
    from ..robots import DHChain

ENVELOPE_SHARE = 0.2  # share of the segment over which the null-space gain ramps in and out
#: planning keeps the joint path this far inside the position limits [rad] (the QP's box then
#: still has room for the feedback and the null-space motion)
LINE_MARGIN = 0.05
#: largest joint step between two neighbouring planning points [rad] of a followable line; a
#: larger one means the continuation jumped branches (the line passes through a singularity)
MAX_POINT_STEP = 0.5
#: a planning point whose limit-aware IK residual exceeds this is off the reachable set [m]
PLAN_RESIDUAL = 1e-6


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
    a one-speed timing (the slowest point's speed for the whole segment) would need [s].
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
    uniform = 15.0 / 8.0 * length * float(np.max(w_raw))  # velocity term of the one-speed timing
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


@dataclass(frozen=True)
class JointMove:
    r"""A rest-to-rest minimum-jerk move in joint space, ``q(t) = q_0 + σ(t/T) (q_1 − q_0)``.

    ``σ(u) = 10u³ − 15u⁴ + 6u⁵``; a convex combination of ``q_0`` and ``q_1``, so it stays inside
    any box holding both. ``duration`` [s] is the shortest for which every joint stays within
    the given fraction of its velocity, acceleration and jerk limits
    (:func:`~qpik.trajectory.minimum_jerk_duration`).
    """

    q0: np.ndarray
    q1: np.ndarray
    duration: float

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q, q̇)`` at ``t`` [s]: (n,) [rad], (n,) [rad/s] (at rest outside ``[0, T]``)."""
        s, ds, _ = minimum_jerk(t / self.duration)
        dq = self.q1 - self.q0
        return self.q0 + s * dq, (ds / self.duration) * dq


def plan_joint_move(
    q0: np.ndarray, q1: np.ndarray, limits: Any, *, speed_fraction: float, min_duration: float
) -> JointMove:
    """The :class:`JointMove` ``q0 → q1`` [rad] within ``speed_fraction`` of ``limits``."""
    dq = np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float)
    eta = speed_fraction
    T = float(min_duration)
    for i, di in enumerate(np.abs(dq)):
        if di > 0.0:
            j = None if limits.j_max is None else eta * float(limits.j_max[i])
            vi, ai = eta * float(limits.v_max[i]), eta * float(limits.a_max[i])
            T = max(T, minimum_jerk_duration(float(di), vi, ai, j))
    return JointMove(np.asarray(q0, dtype=float).copy(), np.asarray(q1, dtype=float).copy(), T)
