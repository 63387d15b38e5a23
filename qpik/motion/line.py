r"""The straight-line joint path of a cold start, and its joint-space fallback (docs/design.md §6).

* Path: the straight segment ``x(q_home) → x_start``. Its joint path ``q(s)``
  (:func:`line_joint_path`, :class:`JointLinePath`) comes from a limit-aware IK continuation
  (:func:`limit_aware_ik`, joint clamping ``LINE_MARGIN`` inside the position limits) at
  ``points`` + 1 points, each seeded with the previous one, and a cubic spline through them.
  Its timing is the time-optimal one (:mod:`qpik.motion.planner`, ``docs/design.md`` §11).
* Feasibility: the line is *infeasible* (``JointLinePath.feasible``, ``reason``) when a point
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

from ..dls import dls_unchecked
from ..trajectory import minimum_jerk, minimum_jerk_duration
from .ik_step import clamped_dls_step
from .planning import KINEMATICS, PlanSteps, drain

if TYPE_CHECKING:  # pragma: no cover
    from scipy.interpolate import CubicSpline

    from ..robots import Robot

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
    robot: Robot, x_target: object, q0: object, **kw: Any
) -> tuple[np.ndarray, float, int]:
    r"""DLS IK of a position inside the joint position limits: ``(q, ‖e‖ [m], iterations)``.

    :func:`limit_aware_ik_steps` run to its end in one call (``kw``: its keywords).
    """
    return drain(limit_aware_ik_steps(robot, x_target, q0, **kw))


def limit_aware_ik_steps(
    robot: Robot,
    x_target: object,
    q0: object,
    *,
    limits: Any = None,
    damping: float = 1e-2,
    nullspace_gain: float = 0.0,
    tolerance: float = 1e-9,
    max_iterations: int = 100,
    margin: float = 0.0,
) -> PlanSteps[tuple[np.ndarray, float, int]]:
    r"""DLS IK of a position inside the joint position limits, one iteration per resume.

    A generator (:mod:`qpik.motion.planning`): it yields the work of its next iteration (one
    forward pass, :data:`~qpik.motion.planning.KINEMATICS`) before doing it and returns
    ``(q, ‖e‖ [m], iterations)``.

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
        yield KINEMATICS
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
        q = np.clip(q + clamped_update(q, jac, e, z, lo, hi, damping), lo, hi)
        it += 1
    return q, err, it


def clamped_update(
    q: np.ndarray,
    jac: np.ndarray,
    e: np.ndarray,
    z: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    damping: float,
) -> np.ndarray:
    """The IK update ``Δq`` (n,) [rad] with joint clamping into ``[lo, hi]``: the compiled
    :func:`~qpik.motion.ik_step.clamped_dls_step`, or :func:`_clamped_step` where its solve
    fails (``jac`` (m, n) [m/rad or 1], ``e`` (m,), ``z`` (n,) the secondary step)."""
    dq = np.empty(q.shape[0])
    jac = np.ascontiguousarray(jac, dtype=float)
    if clamped_dls_step(q, jac, e, np.asarray(z, dtype=float), lo, hi, damping, dq):
        return dq
    return _clamped_step(q, jac, e, z, lo, hi, damping)


def _clamped_step(
    q: np.ndarray,
    jac: np.ndarray,
    e: np.ndarray,
    z: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    damping: float,
) -> np.ndarray:
    """The clamped update of :func:`~qpik.motion.ik_step.clamped_dls_step` in plain Python,
    with :func:`~qpik.dls.dls_unchecked`'s answers for a singular or non-finite system."""
    free = np.ones(q.shape[0], dtype=bool)
    dq = np.zeros(q.shape[0])
    while free.any():
        dq_free = dls_unchecked(jac[:, free], e - jac[:, ~free] @ dq[~free], damping, z[free])
        trial = q.copy()
        trial[free] += dq_free
        out = free & ((trial < lo) | (trial > hi))
        if not out.any():
            dq[free] = dq_free
            break
        dq[out] = np.clip(trial[out], lo[out], hi[out]) - q[out]
        free &= ~out
    return dq


def in_limit_ik(
    robot: Robot, x_target: object, q_ref: np.ndarray, **kw: Any
) -> tuple[np.ndarray, float]:
    """An IK solution of ``x_target`` inside the position limits, near ``q_ref``: ``(q, ‖e‖)``.

    :func:`in_limit_ik_steps` run to its end in one call (``kw``: its keywords).
    """
    return drain(in_limit_ik_steps(robot, x_target, q_ref, **kw))


def in_limit_ik_steps(
    robot: Robot,
    x_target: object,
    q_ref: np.ndarray,
    *,
    limits: Any = None,
    seeds: list[np.ndarray] | tuple[np.ndarray, ...] = (),
    margin: float = 0.0,
    tolerance: float = 1e-4,
    max_iterations: int = 500,
    **kw: Any,
) -> PlanSteps[tuple[np.ndarray, float]]:
    """An IK solution of ``x_target`` inside the position limits, near ``q_ref``, in steps
    (:mod:`qpik.motion.planning`): returns ``(q, ‖e‖)``.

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
        q, err, _ = yield from limit_aware_ik_steps(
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


@dataclass(frozen=True)
class JointLinePath:
    """The joint path ``q(s)`` of the straight segment ``p0 → p1`` (:func:`line_joint_path`).

    Attributes
    ----------
    p0, p1 : (3,) arrays
        Ends of the segment [m].
    length : float
        ``L = ‖p1 − p0‖`` [m].
    q_path : (points + 1, n) array
        The limit-aware IK continuation at ``s_k = k L / points`` [rad] (one row when ``L = 0``).
    ik_residual : float
        Largest IK residual of the points [m].
    feasible : bool
        False when the line cannot be held within the position limits.
    reason : str
        Why not ("" when feasible).
    """

    p0: np.ndarray
    p1: np.ndarray
    length: float
    q_path: np.ndarray
    ik_residual: float
    feasible: bool = True
    reason: str = ""

    @property
    def direction(self) -> np.ndarray:
        """``d = (p1 − p0) / L`` (3,) [1] (zero when ``L = 0``)."""
        if self.length == 0.0:
            return np.zeros(3)
        return (self.p1 - self.p0) / self.length

    def spline(self) -> CubicSpline:
        """``q(s)``, ``s ∈ [0, L]`` [m] → [rad]: the cubic spline through :attr:`q_path`."""
        from scipy.interpolate import CubicSpline

        return CubicSpline(np.linspace(0.0, self.length, self.q_path.shape[0]), self.q_path)


def line_joint_path(
    robot: Robot, q_home: np.ndarray, x_target: np.ndarray, **kw: Any
) -> JointLinePath:
    """The joint path of the segment ``x(q_home) → x_target`` (module doc).

    :func:`line_joint_path_steps` run to its end in one call (``kw``: its keywords).
    """
    return drain(line_joint_path_steps(robot, q_home, x_target, **kw))


def line_joint_path_steps(
    robot: Robot,
    q_home: np.ndarray,
    x_target: np.ndarray,
    *,
    limits: Any = None,
    points: int = 128,
) -> PlanSteps[JointLinePath]:
    """The joint path of the segment ``x(q_home) → x_target``, in steps
    (:mod:`qpik.motion.planning`).

    :func:`limit_aware_ik` at ``points`` + 1 equally spaced points of the line, each seeded with
    the previous one, ``LINE_MARGIN`` inside the position limits; feasibility as in the module
    doc. The continuation stops at the first point that fails (the line is infeasible from
    there; ``q_path`` ends at that point), so an unreachable start is found after at most one
    failed IK per point reached. A segment shorter than 1e-12 m has ``L = 0`` and the one point
    ``q_home``.
    """
    yield KINEMATICS
    lim = robot.limits if limits is None else limits
    q0 = np.asarray(q_home, dtype=float)
    x_home = np.asarray(robot.position(q0), dtype=float)
    x_t = np.asarray(x_target, dtype=float)
    delta = x_t - x_home
    length = float(np.linalg.norm(delta))
    if length < 1e-12:
        return JointLinePath(x_home, x_t, 0.0, q0[None].copy(), 0.0)
    d = delta / length
    q = q0.copy()
    qs = [q0.copy()]
    residual = 0.0
    reason = ""
    for k, sk in enumerate(np.linspace(0.0, length, points + 1)[1:], start=1):
        q_next, err, _ = yield from limit_aware_ik_steps(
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
        if reason:
            break
    return JointLinePath(x_home, x_t, length, np.array(qs), residual, not reason, reason)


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
