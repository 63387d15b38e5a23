"""The online cold start of a pose (ColdStart with a (4, 4) start) from a hand-written loop.

The loop is the user's: ``q ← q + v dt`` on the commanded joint position, the model's pose
``X(q)`` as the measurement, no qpik simulator. Every sample is checked with the test's own
limit checker (:func:`conftest.joint_limit_violations`), on the 7-DOF URDF example arm and on the
Panda (DH).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import joint_limit_violations
from scipy.spatial.transform import Rotation, Slerp

import qpik
from qpik import ControllerConfig, InvalidInputError, QPController
from qpik.motion import ColdStart, MotionPhase, MotionStatus, PoseColdStart
from qpik.motion.pose_line import plan_pose_line
from qpik.trajectory import segment_distance

DT = 1e-3  # [s]
LINE_TOL = 1e-5  # [m]: 0.01 mm from the straight line without noise
ANGLE_TOL = 1e-3  # [rad]: final orientation error
POSITION_TOL = 1e-4  # [m]: final position error
#: [rad]: largest rotation of the tip off the slerp's axis, and the largest lag of the
#: rotation's progress behind the position's (the two share one time law; both follow the
#: reference within the feedback's lag of a few µm over ~0.1 m, i.e. ~1e-4 of the move)
GEODESIC_TOL = 1e-3
NO_STALL = 0.1  # [s]: 5/K at K = 50 1/s, five time constants of the feedback


def angle(r: np.ndarray) -> float:
    """Rotation angle of ``r`` (3, 3) [rad]."""
    return float(np.linalg.norm(Rotation.from_matrix(r).as_rotvec()))


def pose_moves(robot, rng: np.random.Generator):  # type: ignore[no-untyped-def]
    """Homes inside the limits (0.3 rad margin) and reachable target poses ``X(q_home + δ)``,
    ``|δ_i| ≤ 0.35`` rad, 0.1–0.2 m and 20–40° away."""
    lim = robot.limits
    lo, hi = np.maximum(lim.q_min + 0.3, -np.pi), np.minimum(lim.q_max - 0.3, np.pi)
    while True:
        q0 = rng.uniform(lo, hi)
        x0, x1 = robot.pose(q0), robot.pose(np.clip(q0 + rng.uniform(-0.35, 0.35, 7), lo, hi))
        dist = np.linalg.norm(x1[:3, 3] - x0[:3, 3])
        turn = angle(x1[:3, :3] @ x0[:3, :3].T)
        if 0.1 <= dist <= 0.2 and np.deg2rad(20.0) <= turn <= np.deg2rad(40.0):
            yield q0, x1


def run(motion: ColdStart, q0: np.ndarray, steps_after: int = 0, events=None, stop_after=None):  # type: ignore[no-untyped-def]
    """Drive ``motion`` from rest at ``q0``; ``events[k]`` is called before cycle ``k``; the loop
    ends ``steps_after`` cycles after the handover, or after ``stop_after`` cycles."""
    q, v, a = q0.copy(), np.zeros(q0.size), np.zeros(q0.size)
    qs, vs, outs = [q.copy()], [], []
    handover = None
    k = 0
    while (handover is None or k < handover + steps_after) and k != stop_after:
        if events and k in events:
            events[k](motion)
        out = motion.step(q, v, a_prev=a)
        if handover is None and out.phase in (MotionPhase.HANDOVER, MotionPhase.TRACKING):
            handover = k
        assert np.all(np.isfinite(out.v)) and (out.step is None or out.step.box.contains(out.v))
        a, v = (out.v - v) / DT, out.v
        q = q + v * DT
        qs.append(q.copy())
        vs.append(v.copy())
        outs.append(out)
        k += 1
        assert k < 10_000, "no handover within 10 s"
    return np.array(qs), np.array(vs), outs, handover


def check_pose_move(robot, q0, target, motion, qs, vs, outs, h) -> None:  # type: ignore[no-untyped-def]
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    assert all(c == 0 for c in counts.values()), counts
    x0 = robot.pose(q0)
    poses = np.array([robot.pose(q) for q in qs[: h + 1]])
    # the tip on the straight segment
    dev = segment_distance(poses[:, :3, 3], x0[:3, 3], target[:3, 3])
    assert dev.max() <= LINE_TOL
    # the orientation on the slerp's geodesic, in step with the position (one time law)
    rv = Rotation.from_matrix(target[:3, :3] @ x0[:3, :3].T).as_rotvec()
    theta, axis = np.linalg.norm(rv), rv / np.linalg.norm(rv)
    turned = Rotation.from_matrix(poses[:, :3, :3] @ x0[:3, :3].T).as_rotvec()
    along = turned @ axis
    assert np.linalg.norm(turned - along[:, None] * axis, axis=1).max() <= GEODESIC_TOL
    delta = target[:3, 3] - x0[:3, 3]
    progress = (poses[:, :3, 3] - x0[:3, 3]) @ delta / (delta @ delta)
    assert np.abs(along / theta - progress).max() <= GEODESIC_TOL
    # converged at the handover, within both tolerances
    assert outs[h].status is MotionStatus.CONVERGED
    final = poses[h]
    assert np.linalg.norm(final[:3, 3] - target[:3, 3]) <= POSITION_TOL
    assert angle(target[:3, :3] @ final[:3, :3].T) <= ANGLE_TOL
    # handover: the velocity change across it within one step of a_max
    assert np.all(np.abs(vs[h] - vs[h - 1]) <= robot.limits.a_max * DT * (1 + 1e-9))
    assert h * DT <= motion.time_cap + DT
    assert outs[0].duration == pytest.approx(motion.duration)
    # no stall: the move ends shortly after the path clock reached T
    done = next(k for k, o in enumerate(outs) if o.progress >= 1.0)
    assert (h - done) * DT <= NO_STALL


@pytest.mark.parametrize(
    ("arm", "seed", "priority"),
    [("example_arm7", 1, "weighted"), ("panda", 2, "weighted"), ("example_arm7", 1, "strict")],
)
def test_a_pose_move_converges_on_the_line_and_the_slerp_within_every_bound(
    arm: str, seed: int, priority: str
) -> None:
    robot = qpik.robots.example_arm7() if arm == "example_arm7" else qpik.robots.panda()
    moves = pose_moves(robot, np.random.default_rng(seed))
    next(moves)  # the first move of seed 1 is a slow one on the URDF arm (1.6 s)
    q0, target = next(moves)
    cfg = ControllerConfig(dt=DT, scale_weight=0.01, use_jerk=True, priority=priority)
    motion = ColdStart(QPController(robot, cfg), target, nullspace_gain=1.0, q=q0)
    assert isinstance(motion, PoseColdStart)
    assert motion.plan is not None and motion.plan.feasible
    qs, vs, outs, h = run(motion, q0, steps_after=30)
    check_pose_move(robot, q0, target, motion, qs, vs, outs, h)
    # holding the start after the handover
    assert outs[-1].phase is MotionPhase.HANDOVER
    assert outs[-1].error <= POSITION_TOL and outs[-1].orientation_error <= ANGLE_TOL


def test_the_pose_line_is_scipy_slerp_on_one_clock() -> None:
    robot = qpik.robots.example_arm7()
    q0, target = next(pose_moves(robot, np.random.default_rng(2)))
    plan = plan_pose_line(robot, q0, target, limits=robot.limits, speed_fraction=1.0,
                          min_duration=DT)  # fmt: skip
    x0 = robot.pose(q0)
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([x0[:3, :3], target[:3, :3]])))
    T = plan.duration
    for t in np.linspace(0.0, T, 7):
        ref = plan.timing.sample(t)
        sigma = np.dot(ref.position - x0[:3, 3], target[:3, 3] - x0[:3, 3]) / np.sum(
            (target[:3, 3] - x0[:3, 3]) ** 2
        )
        sigma = min(sigma, 1.0)  # 1 ± a rounding at t = T; Slerp takes [0, 1]
        want = slerp([sigma]).as_matrix()[0]
        assert angle(ref.orientation @ want.T) <= 1e-9
    end = plan.timing.sample(T)
    assert np.allclose(end.position, target[:3, 3], atol=1e-12)
    assert angle(end.orientation @ target[:3, :3].T) <= 1e-9
    assert np.allclose(end.velocity, 0.0) and np.allclose(end.angular_velocity, 0.0)
    # the twist is the derivative of the pose (central difference at mid-move, h = 1 µs)
    t, dh = 0.5 * T, 1e-6
    a, b = plan.timing.sample(t - dh), plan.timing.sample(t + dh)
    mid = plan.timing.sample(t)
    w = Rotation.from_matrix(b.orientation @ a.orientation.T).as_rotvec() / (2 * dh)
    assert np.allclose((b.position - a.position) / (2 * dh), mid.velocity, rtol=1e-4, atol=1e-9)
    assert np.allclose(w, mid.angular_velocity, rtol=1e-4, atol=1e-9)


def test_an_unreachable_pose_takes_the_capped_joint_space_fallback() -> None:
    robot = qpik.robots.example_arm7()
    q0 = np.array([0.3, 0.6, -0.2, -1.2, 0.3, 0.8, 0.1])
    target = robot.pose(q0)
    target[:3, 3] += [0.0, 0.0, 0.5]  # beyond the arm's reach above this home
    ctrl = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01))
    motion = ColdStart(ctrl, target, q=q0, time_cap=0.3)
    assert motion.plan is not None and not motion.plan.feasible and motion.plan.reason
    qs, vs, outs, h = run(motion, q0)
    assert motion.info()["fallback"] == "joint_space_min_jerk"
    assert outs[h].status in (MotionStatus.TIME_CAPPED, MotionStatus.LINE_INFEASIBLE)
    assert h * DT <= motion.time_cap + DT
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    counts.pop("jerk")  # the controller has no jerk bound here
    assert all(c == 0 for c in counts.values()), counts


def test_the_fallback_of_an_infeasible_pose_line_ends_at_the_pose() -> None:
    """A reachable pose whose line the planner declares infeasible: the joint-space fallback
    aims at an IK solution of the whole pose, so the arm arrives at its position and its
    orientation (a position-only IK goal would leave the orientation free)."""
    import dataclasses

    from qpik.motion.pose_line import PoseLineMove

    robot = qpik.robots.example_arm7()
    q0, target = next(pose_moves(robot, np.random.default_rng(3)))

    def infeasible(*args, **kw):  # type: ignore[no-untyped-def]
        return dataclasses.replace(plan_pose_line(*args, **kw), feasible=False, reason="test")

    ctrl = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01))
    motion = ColdStart(ctrl, target, q=q0, planner=infeasible)
    assert motion.move_type is PoseLineMove and not motion.plan.feasible
    qs, vs, outs, h = run(motion, q0)
    assert outs[h].status is MotionStatus.LINE_INFEASIBLE
    assert all(o.kind.value == "joint_move" for o in outs[:h])
    final = robot.pose(qs[h])
    assert np.linalg.norm(final[:3, 3] - target[:3, 3]) <= POSITION_TOL
    assert angle(target[:3, :3] @ final[:3, :3].T) <= ANGLE_TOL
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    counts.pop("jerk")  # the controller has no jerk bound here
    assert all(c == 0 for c in counts.values()), counts


def _not_rigid() -> list[np.ndarray]:
    scaled = np.diag([1.1, 1.0, 1.0, 1.0])
    bottom = np.eye(4)
    bottom[3, 0] = 0.2
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])
    nan = np.eye(4)
    nan[0, 3] = np.nan
    return [scaled, bottom, mirror, nan]


@pytest.mark.parametrize("bad", _not_rigid(), ids=["scaled", "last_row", "mirror", "nan"])
def test_a_start_that_is_not_a_rigid_transform_is_rejected(bad: np.ndarray) -> None:
    robot = qpik.robots.example_arm7()
    ctrl = QPController(robot, ControllerConfig(dt=DT))
    with pytest.raises(InvalidInputError, match="start"):
        ColdStart(ctrl, bad)
    good = robot.pose(np.full(7, 0.3))
    motion = ColdStart(ctrl, good)
    before = motion.target.copy()
    with pytest.raises(InvalidInputError, match="new_start"):
        motion.retarget(bad)
    with pytest.raises(InvalidInputError, match="x_measured"):
        motion.step(np.full(7, 0.3), np.zeros(7), x_measured=bad)
    assert motion.plan is None and motion.phase is MotionPhase.COLD_START
    assert np.array_equal(motion.target, before)


def test_bad_pose_options_are_rejected_with_the_field() -> None:
    robot = qpik.robots.example_arm7()
    ctrl = QPController(robot, ControllerConfig(dt=DT))
    good = robot.pose(np.full(7, 0.3))
    with pytest.raises(InvalidInputError, match="orientation_tolerance"):
        ColdStart(ctrl, good, orientation_tolerance=0.0)
    with pytest.raises(InvalidInputError, match="trajectory"):
        ColdStart(ctrl, good, trajectory=object())  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="q"):
        ColdStart(ctrl, good, q=np.zeros(6))


class TurningPose:
    """A pose trajectory: the tip at ``pose`` turning about world z at ``rate`` [rad/s] about
    its own position (``R(t) = R_z(rate t) R_0``, ``ω = rate e_z``, ``ṗ = 0``)."""

    def __init__(self, pose: np.ndarray, rate: float) -> None:
        self.pose, self.rate = pose, rate

    def sample(self, t: float):  # type: ignore[no-untyped-def]
        from qpik.motion import PoseSample

        turn = Rotation.from_rotvec([0.0, 0.0, self.rate * t]).as_matrix()
        return PoseSample(
            self.pose[:3, 3], np.zeros(3), turn @ self.pose[:3, :3], np.array([0, 0, self.rate])
        )


def test_tracking_a_pose_trajectory_after_the_handover() -> None:
    robot = qpik.robots.panda()
    q0, target = next(pose_moves(robot, np.random.default_rng(2)))
    traj = TurningPose(target, 0.5)  # [rad/s]
    ctrl = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01))
    motion = ColdStart(ctrl, target, trajectory=traj, ramp_time=0.2, q=q0)
    qs, vs, outs, h = run(motion, q0, steps_after=400)
    assert outs[h].status is MotionStatus.CONVERGED
    phases = [o.phase for o in outs[h:]]
    assert phases.index(MotionPhase.TRACKING) == 200  # the 0.2 s ramp, at 1 ms
    # the commanded arm follows the ramped reference: within 0.1 mm and 1e-3 rad
    for k in range(h, len(outs)):
        x, ref = robot.pose(qs[k]), outs[k].reference
        assert np.linalg.norm(x[:3, 3] - ref[:3, 3]) <= POSITION_TOL
        assert angle(ref[:3, :3] @ x[:3, :3].T) <= ANGLE_TOL
    # it did turn: 0.5 rad/s for the last 0.2 s plus the ramp's 0.1 s equivalent
    assert angle(robot.pose(qs[-1])[:3, :3] @ target[:3, :3].T) == pytest.approx(0.15, abs=2e-3)
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    counts.pop("jerk")
    assert all(c == 0 for c in counts.values()), counts


def test_a_pose_retarget_mid_move_stays_bounded_and_converges_and_stop_brakes() -> None:
    robot = qpik.robots.panda()
    moves = pose_moves(robot, np.random.default_rng(2))
    q0, target = next(moves)
    x0 = robot.pose(q0)
    new = x0.copy()  # back towards the home pose, 5 cm higher
    new[2, 3] += 0.05
    ctrl = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01))
    motion = ColdStart(ctrl, target, q=q0)
    at = int(0.5 * motion.duration / DT)
    qs, vs, outs, h = run(motion, q0, events={at: lambda m: m.retarget(new)})
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    counts.pop("jerk")
    assert all(c == 0 for c in counts.values()), counts
    assert np.max(np.abs(vs[at - 1])) > 0.1  # it was moving when retargeted
    assert outs[h].status is MotionStatus.CONVERGED
    final = robot.pose(qs[h])
    assert np.linalg.norm(final[:3, 3] - new[:3, 3]) <= POSITION_TOL
    assert angle(new[:3, :3] @ final[:3, :3].T) <= ANGLE_TOL
    # the new line starts where the arm came to rest
    assert motion.q_home is not None
    k0 = next(k for k in range(at, h) if np.allclose(qs[k], motion.q_home, atol=0.0))
    p = np.array([robot.position(q) for q in qs[k0 : h + 1]])
    assert segment_distance(p, robot.position(motion.q_home), new[:3, 3]).max() <= LINE_TOL
    # stop: from a fresh move, brake to rest inside the bounds
    motion = ColdStart(ctrl, target, q=q0)
    qs, vs, outs, _ = run(motion, q0, events={at: lambda m: m.stop()}, stop_after=at + 300)
    assert outs[-1].phase is MotionPhase.STOPPING and outs[-1].status is MotionStatus.STOPPED
    assert not np.any(vs[-1])
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    counts.pop("jerk")
    assert all(c == 0 for c in counts.values()), counts


def test_the_pose_drift_is_the_second_order_term_of_a_step() -> None:
    """``d(dt) = (e(X(q + v dt), X(q)) − J v dt)/dt ≈ c dt``: halving ``dt`` halves it (to
    first order; the ratio's error is O(dt) ≈ 1e-3 here), and it vanishes at rest."""
    from qpik.motion import PoseReference

    robot = qpik.robots.example_arm7()
    rng = np.random.default_rng(4)
    ref = PoseReference(robot)
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, 7)
        v = rng.uniform(-1.0, 1.0, 7)  # [rad/s]
        d1, d2 = ref.drift(q, v, 2e-3), ref.drift(q, v, 1e-3)
        assert np.linalg.norm(d1) > 1e-6  # a curved map: the drift is not zero
        assert np.allclose(d1, 2.0 * d2, rtol=0.0, atol=5e-3 * np.linalg.norm(d1))
        assert not np.any(ref.drift(q, np.zeros(7), 1e-3))


def test_pose_ik_reaches_a_reachable_pose_inside_the_margin() -> None:
    from qpik.motion.pose_line import pose_ik

    robot = qpik.robots.panda()
    rng = np.random.default_rng(8)
    lim = robot.limits
    for _ in range(3):
        q0 = rng.uniform(lim.q_min + 0.3, lim.q_max - 0.3)
        target = robot.pose(q0 + rng.uniform(-0.2, 0.2, 7))
        q, e_p, e_r, _ = pose_ik(robot, target, q0, margin=0.05)
        assert e_p <= 1e-9 and e_r <= 1e-9  # [m], [rad]
        assert np.all(q >= lim.q_min + 0.05 - 1e-12) and np.all(q <= lim.q_max - 0.05 + 1e-12)
        x = robot.pose(q)
        assert np.linalg.norm(x[:3, 3] - target[:3, 3]) <= 1e-9
        assert angle(target[:3, :3] @ x[:3, :3].T) <= 1e-9


class CollapsingScale:
    """A controller whose task scale collapses to 1e-6 wherever the pose task's scalable twist
    is small: below ``0.1 K ε`` = 5e-4 m/s and ``0.1 K ε_R`` = 5e-3 rad/s (K = 50 1/s), where
    feedback alone follows the reference within a tenth of the tolerances."""

    def __init__(self, inner: QPController) -> None:
        self.inner = inner
        self.robot, self.config, self.limits = inner.robot, inner.config, inner.limits
        self.box = inner.box

    def step(self, *args, tasks=None, **kw):  # type: ignore[no-untyped-def]
        import dataclasses

        from qpik.tasks import PoseTask

        res = self.inner.step(*args, tasks=tasks, **kw)
        if tasks is None:  # the u form with the 6-row twist
            us = kw.get("u_scalable")
        else:
            flat = [t for level in tasks for t in (level if isinstance(level, list) else [level])]
            us = next(t.scalable for t in flat if isinstance(t, PoseTask))
        if us is not None and np.linalg.norm(us[:3]) < 5e-4 and np.linalg.norm(us[3:]) < 5e-3:
            return dataclasses.replace(res, scale=1e-6)
        return res


def test_a_collapsing_scale_near_the_end_does_not_hold_the_pose_clock() -> None:
    robot = qpik.robots.panda()
    q0, target = next(pose_moves(robot, np.random.default_rng(2)))
    inner = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01))
    motion = ColdStart(CollapsingScale(inner), target, q=q0)
    qs, vs, outs, h = run(motion, q0)
    assert any(o.scale == 1e-6 for o in outs[:h])  # the stub did collapse the scale
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    counts.pop("jerk")
    assert all(c == 0 for c in counts.values()), counts
    assert outs[h].status is MotionStatus.CONVERGED
    assert h * DT <= motion.duration + NO_STALL
