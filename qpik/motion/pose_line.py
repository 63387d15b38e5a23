r"""The straight pose move: the position on the segment, the orientation by slerp, one time law.

From the tip pose ``X_0 = (R_0, p_0) = X(q_home)`` to the target ``X_1 = (R_1, p_1)``, with one
path parameter ``σ ∈ [0, 1]`` (unitless):

.. math::

    p(σ) = p_0 + σ\,Δp, \qquad R(σ) = \exp(σ\,[θ a]_\times)\, R_0, \qquad
    Δp = p_1 - p_0, \quad θ a = \mathrm{rotvec}(R_1 R_0^T),

``R(σ)`` being the slerp of ``R_0`` and ``R_1`` (scipy's ``Slerp`` gives the same rotation:
``R_0 \exp(σ \log(R_0^T R_1)) = \exp(σ \log(R_1 R_0^T)) R_0``), the shorter rotation. The
reference twist is ``[Δp\,σ̇; θ a\,σ̇]``.

* Joint path ``q(σ)``: a pose IK continuation (:func:`pose_ik`: damped least squares on the 6-D
  error with the joint clamping of :func:`~qpik.motion.line.limit_aware_ik`, ``LINE_MARGIN``
  inside the position limits) at ``points + 1`` values of ``σ``, each seeded with the previous
  solution, and a cubic spline through them.
* Timing: :func:`~qpik.motion.timing.time_optimal` on that spline with ``length = 1``: the path
  parameter is ``σ`` rather than an arc length [m], so ``ṡ = σ̇`` is in 1/s; ``time_optimal``
  only needs ``L > 0`` and the path derivatives ``d^ν q / dσ^ν`` [rad].
* Feasibility: as for a position line, the move is infeasible when a point's IK residual is
  larger than ``PLAN_RESIDUAL`` [m] (or ``PLAN_ROTATION_RESIDUAL`` [rad]) or the joint path
  jumps by more than ``MAX_POINT_STEP`` between neighbours; the online controller then runs
  the joint-space fallback to an in-limit IK solution of the pose (:func:`in_limit_pose_ik`).

:class:`PoseLineMove` is the :class:`~qpik.motion.move.LineMove` of a pose: the same clocks,
time cap and fallback, sampling ``X_d(τ)`` (4, 4) and aiming the fallback at the pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..tasks.pose import pose_error
from .line import LINE_MARGIN, MAX_POINT_STEP, PLAN_RESIDUAL, clamped_update
from .move import LineMove
from .pose import PoseSample, pose_of, pose_sample
from .reference import PlannedPath
from .timing import PathTiming, time_optimal

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot

#: a planning point whose orientation residual exceeds this is off the reachable set [rad]
PLAN_ROTATION_RESIDUAL = 1e-6
#: IK points along the pose line [1]
POSE_POINTS = 64


def pose_ik(
    robot: Robot,
    target: np.ndarray,
    q0: object,
    *,
    limits: Any = None,
    damping: float = 1e-2,
    tolerance: float = 1e-10,
    max_iterations: int = 100,
    margin: float = 0.0,
) -> tuple[np.ndarray, float, float, int]:
    r"""DLS IK of a pose inside the position limits: ``(q, ‖e_p‖ [m], ‖e_R‖ [rad], iterations)``.

    ``q ← q + J_λ e``, ``e = [p* − p; rotvec(R* Rᵀ)]`` (6,), ``J`` the (6, n) pose Jacobian,
    with *joint clamping*: a joint whose update would leave ``[q_min + margin, q_max − margin]``
    (widened to contain ``q0``) is set onto the face, its motion is removed from ``e`` and the
    other joints are solved again (the scheme of :func:`~qpik.motion.line.limit_aware_ik`).
    Stops when ``‖e‖ < tolerance`` or after ``max_iterations``.
    """
    lim = robot.limits if limits is None else limits
    q = np.asarray(q0, dtype=float).copy()
    half = 0.5 * (lim.q_max - lim.q_min)
    m = np.minimum(margin, 0.5 * half)
    lo, hi = np.minimum(lim.q_min + m, q), np.maximum(lim.q_max - m, q)
    n = q.shape[0]
    it = 0
    while True:
        e = pose_error(target, robot.pose(q))
        if float(np.linalg.norm(e)) < tolerance or it >= max_iterations:
            break
        jac = robot.pose_jacobian(q)
        q = np.clip(q + clamped_update(q, jac, e, np.zeros(n), lo, hi, damping), lo, hi)
        it += 1
    return q, float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:])), it


def in_limit_pose_ik(
    robot: Robot,
    target: np.ndarray,
    q_ref: np.ndarray,
    *,
    limits: Any = None,
    seeds: list[np.ndarray] | tuple[np.ndarray, ...] = (),
    margin: float = 0.0,
    tolerance: float = 1e-6,
) -> tuple[np.ndarray, float]:
    """An IK solution of the pose ``target`` inside the position limits: ``(q, ‖e‖)``.

    :func:`pose_ik` from ``q_ref``, then from ``seeds`` and from the middle of the joint range;
    the first whose residual ``‖e‖`` is below ``tolerance`` wins, else the smallest residual.
    """
    lim = robot.limits if limits is None else limits
    mid = np.clip(
        0.5 * (np.maximum(lim.q_min, -np.pi) + np.minimum(lim.q_max, np.pi)), -np.pi, np.pi
    )
    best: tuple[float, np.ndarray] = (math.inf, np.asarray(q_ref, dtype=float))
    for seed in [q_ref, *seeds, mid]:
        q, ep, er, _ = pose_ik(robot, target, seed, limits=lim, max_iterations=500, margin=margin)
        err = math.hypot(ep, er)
        if err < best[0]:
            best = (err, np.clip(q, lim.q_min, lim.q_max))
        if err < tolerance:
            break
    return best[1], best[0]


@dataclass(frozen=True)
class PoseLine:
    """The timed pose line (module doc): ``sample(τ)`` gives a :class:`PoseSample`.

    Attributes
    ----------
    start : (4, 4) array
        ``X_0``.
    delta : (3,) array
        ``Δp`` [m].
    rotvec : (3,) array
        ``θ a`` [rad], world frame.
    timing : PathTiming or None
        ``σ(t)`` (None: a move of zero length, at rest).
    """

    start: np.ndarray
    delta: np.ndarray
    rotvec: np.ndarray
    timing: PathTiming | None
    min_duration: float

    @property
    def duration(self) -> float:
        """``T`` [s]."""
        return self.min_duration if self.timing is None else float(self.timing.duration)

    def at(self, sigma: float) -> np.ndarray:
        """``X(σ)`` (4, 4)."""
        from scipy.spatial.transform import Rotation

        rot = Rotation.from_rotvec(sigma * self.rotvec).as_matrix() @ self.start[:3, :3]
        return pose_of(rot, self.start[:3, 3] + sigma * self.delta)

    def clock(self, t: float) -> tuple[float, float]:
        """``(σ, σ̇)`` [1, 1/s] at ``t`` [s]."""
        if self.timing is None:
            return 1.0, 0.0
        s, ds, _ = self.timing.sample(t)
        return min(max(s, 0.0), 1.0), ds

    def sample(self, t: float) -> PoseSample:
        """The pose and its twist ``[Δp σ̇; θ a σ̇]`` at ``t`` [s]."""
        s, ds = self.clock(t)
        x = self.at(s)
        return PoseSample(x[:3, 3], self.delta * ds, x[:3, :3], self.rotvec * ds)


def plan_pose_line(
    robot: Robot,
    q: np.ndarray,
    x_target: np.ndarray,
    *,
    limits: Any,
    speed_fraction: float,
    min_duration: float,
    points: int = POSE_POINTS,
) -> PlannedPath:
    """Plan the pose line ``X(q) → x_target`` (4, 4) (module doc); the planner of a pose start.

    Parameters
    ----------
    robot : robot
        Any object of the robot protocol.
    q : (n,) array
        Joint position the move starts from [rad].
    x_target : (4, 4) array
        Target pose.
    limits : JointLimits
        The limits the timing respects.
    speed_fraction : float
        ``η``: share of the joint limits planned [1] (``time_optimal``'s ``margin``).
    min_duration : float
        Lower bound of ``T`` [s].
    points : int
        IK points along the line, ``>= 2``.
    """
    q0 = np.asarray(q, dtype=float)
    x0 = np.asarray(robot.pose(q0), dtype=float)
    delta = x_target[:3, 3] - x0[:3, 3]
    from scipy.spatial.transform import Rotation

    rotvec = Rotation.from_matrix(x_target[:3, :3] @ x0[:3, :3].T).as_rotvec()
    length, angle = float(np.linalg.norm(delta)), float(np.linalg.norm(rotvec))
    facts: dict[str, Any] = {"segment_length": length, "rotation_angle": angle}
    if length < 1e-12 and angle < 1e-12:
        line = PoseLine(x0, delta, rotvec, None, min_duration)
        return PlannedPath(line, True, "", q0.copy(), facts, None)
    sig = np.linspace(0.0, 1.0, points + 1)
    line = PoseLine(x0, delta, rotvec, None, min_duration)
    qs, res_p, res_r, reason = [q0.copy()], 0.0, 0.0, ""
    for k in range(1, points + 1):
        q_next, ep, er, _ = pose_ik(
            robot, line.at(sig[k]), qs[-1], limits=limits, max_iterations=50, margin=LINE_MARGIN
        )
        res_p, res_r = max(res_p, ep), max(res_r, er)
        step = float(np.max(np.abs(q_next - qs[-1])))
        if not reason and (ep > PLAN_RESIDUAL or er > PLAN_ROTATION_RESIDUAL):
            reason = (
                f"the pose at σ = {sig[k]:.3g} is not reachable within the position limits from "
                f"the line's continuation (IK residual {ep * 1e3:.3g} mm, {er:.3g} rad)"
            )
        elif not reason and step > MAX_POINT_STEP:
            reason = (
                f"the joint path jumps {step:.3g} rad between σ = {sig[k - 1]:.3g} and "
                f"{sig[k]:.3g}: the line passes through a singularity"
            )
        qs.append(q_next)
    q_path = np.array(qs)
    from scipy.interpolate import CubicSpline

    spline = CubicSpline(sig, q_path, axis=0)
    planned = time_optimal(
        spline, 1.0, limits.v_max, limits.a_max, j_max=limits.j_max, margin=speed_fraction
    )
    timing = None if planned.duration < min_duration else planned
    line = PoseLine(x0, delta, rotvec, timing, min_duration)

    def joint_reference(tau: float) -> tuple[np.ndarray, np.ndarray]:
        s, ds = line.clock(tau)
        return spline(s), spline(s, 1) * ds

    facts.update(
        planning_ik_residual=res_p,
        planning_ik_rotation_residual=res_r,
        timing="time_optimal",
        timing_status=None if timing is None else timing.status.value,
    )
    return PlannedPath(line, not reason, reason, q_path[-1].copy(), facts, joint_reference)


class PoseLineMove(LineMove):
    """A :class:`~qpik.motion.move.LineMove` of a pose (module doc)."""

    @staticmethod
    def fallback_joints(
        robot: Robot, target: np.ndarray, q: np.ndarray, *, limits: Any, seed: np.ndarray
    ) -> np.ndarray:
        """An IK solution of the pose ``target`` (4, 4) inside the position limits
        (``LINE_MARGIN`` inside; :func:`in_limit_pose_ik` from ``q`` and ``seed``) [rad]."""
        q1, _ = in_limit_pose_ik(robot, target, q, limits=limits, seeds=[seed], margin=LINE_MARGIN)
        return q1

    def reference(self, tau: float) -> np.ndarray:
        """``X_d(τ)`` (4, 4): the pose of the plan's sample."""
        return pose_sample(self.plan.timing.sample(tau))[0]
