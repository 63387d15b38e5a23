"""The online cold start (qpik.motion.ColdStart) driven from a hand-written loop.

The loop is the user's: ``q ← q + v dt`` on the commanded joint position, the model's ``x(q)`` as
the measurement, no qpik simulator. Every sample is checked with the test's own limit checker
(:func:`conftest.joint_limit_violations`) on the paper arm and the Panda.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import toppra
import toppra.algorithm
import toppra.constraint
from conftest import joint_limit_violations

import qpik
from qpik import ControllerConfig, InvalidInputError, QPController
from qpik.motion import ColdStart, MotionPhase, MotionStatus
from qpik.motion.line import line_joint_path
from qpik.sim.scenario import ColdStartConfig
from qpik.trajectory import Ellipse, segment_distance

DT = 1e-3  # [s]
LINE_TOL = 1e-5  # [m]: 0.01 mm from the straight line without noise
NO_STALL = 0.1  # [s]: 5/K at K = 50 1/s, five time constants of the feedback


def run(motion: ColdStart, q0: np.ndarray, steps_after: int = 0, events=None):  # type: ignore[no-untyped-def]
    """Drive ``motion`` from rest at ``q0``; ``events[k]`` is called before cycle ``k``."""
    q, v, a = q0.copy(), np.zeros(q0.size), np.zeros(q0.size)
    qs, vs, outs = [q.copy()], [], []
    handover = None
    k = 0
    while handover is None or k < handover + steps_after:
        if events and k in events:
            events[k](motion)
        out = motion.step(q, v, a_prev=a)
        if handover is None and out.phase in (MotionPhase.HANDOVER, MotionPhase.TRACKING):
            handover = k
        assert (np.all(np.isfinite(out.v)) and out.step is None) or out.step.box.contains(out.v)
        a, v = (out.v - v) / DT, out.v
        q = q + v * DT
        qs.append(q.copy())
        vs.append(v.copy())
        outs.append(out)
        k += 1
        assert k < 20_000, "no handover within 20 s"
    return np.array(qs), np.array(vs), outs, handover


def check_move(robot, q0, x_start, motion, qs, vs, outs, h, *, jerk: bool) -> None:  # type: ignore[no-untyped-def]
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    if not jerk:
        counts.pop("jerk", None)
    assert all(c == 0 for c in counts.values()), counts
    x = np.array([robot.position(q) for q in qs[: h + 1]])
    assert segment_distance(x, robot.position(q0), x_start).max() <= LINE_TOL
    assert outs[h].status is MotionStatus.CONVERGED
    assert np.linalg.norm(robot.position(qs[h]) - x_start) < motion.tolerance
    # handover: the velocity change across it stays within one step of a_max
    assert np.all(np.abs(vs[h] - vs[h - 1]) <= robot.limits.a_max * DT * (1 + 1e-9))
    # duration known up front (from the move's first cycle: a plan over cycles holds before),
    # and no overrun
    planning = sum(o.kind.value == "hold" for o in outs[:h])
    assert all(o.kind.value == "hold" for o in outs[:planning])
    assert outs[planning].duration == pytest.approx(motion.duration)
    assert (h - planning) * DT <= motion.time_cap + DT
    # no stall: the move ends shortly after the path clock reached T
    done = next(k for k, o in enumerate(outs) if o.progress >= 1.0)
    assert (h - done) * DT <= NO_STALL


def test_paper_arm_default_move_with_the_jerk_bound() -> None:
    robot = qpik.robots.paper_arm()
    q0, x_start = np.full(5, 0.5), np.array([0.070, 0.030, 0.060])
    ctrl = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01, use_jerk=True))
    motion = ColdStart(ctrl, x_start, q=q0)
    assert motion.duration is not None and motion.duration > 0.0  # planned at construction
    qs, vs, outs, h = run(motion, q0, steps_after=50)
    check_move(robot, q0, x_start, motion, qs, vs, outs, h, jerk=True)
    assert [o.phase for o in outs[h : h + 2]] == [MotionPhase.HANDOVER] * 2


def toppra_duration(robot, q0, x_start) -> float:  # type: ignore[no-untyped-def]
    """toppra's rest-to-rest duration [s] of the line's joint path under ``|q̇| ≤ v_max``,
    ``|q̈| ≤ a_max``: the independent time-optimal reference (same IK points, same spline)."""
    toppra.setup_logging("ERROR")
    spline = line_joint_path(robot, q0, x_start).spline()
    lim = robot.limits
    constraints = [
        toppra.constraint.JointVelocityConstraint(lim.v_max),
        toppra.constraint.JointAccelerationConstraint(lim.a_max),
    ]
    path = toppra.SplineInterpolator(spline.x, spline(spline.x))
    grid = np.linspace(0.0, spline.x[-1], 1001)
    algo = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid)
    return float(algo.compute_trajectory(0.0, 0.0).duration)


@pytest.mark.parametrize("use_jerk", [False, True])
def test_default_move_synchronises_within_1_1_of_toppra(use_jerk: bool) -> None:
    """The executed move, not the plan: the end effector is within 0.1 mm of the start for good
    at most 1.1x toppra's duration of the same joint path and limits, on the line to 0.01 mm,
    with no sample over a limit (the jerk's too when the box bounds it)."""
    robot = qpik.robots.paper_arm()
    q0, x_start = np.full(5, 0.5), np.array([0.070, 0.030, 0.060])
    reference = toppra_duration(robot, q0, x_start)
    ctrl = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01, use_jerk=use_jerk))
    motion = ColdStart(ctrl, x_start, q=q0)
    qs, vs, outs, h = run(motion, q0, steps_after=100)
    check_move(robot, q0, x_start, motion, qs, vs, outs, h, jerk=use_jerk)
    err = np.linalg.norm(np.array([robot.position(q) for q in qs]) - x_start, axis=1)
    sync = (np.flatnonzero(err >= 1e-4)[-1] + 1) * DT  # first time it stays within 0.1 mm
    assert sync <= 1.1 * reference


def random_moves(robot, rng: np.random.Generator, count: int, spread: float):  # type: ignore[no-untyped-def]
    """``count`` homes inside the limits (0.3 rad margin) and reachable targets ``x(q_home + δ)``,
    ``|δ_i| <= spread`` rad."""
    lim = robot.limits
    lo, hi = np.maximum(lim.q_min + 0.3, -np.pi), np.minimum(lim.q_max - 0.3, np.pi)
    for _ in range(count):
        q0 = rng.uniform(lo, hi)
        q1 = np.clip(q0 + rng.uniform(-spread, spread, q0.size), lo, hi)
        yield q0, robot.position(q1)


@pytest.mark.parametrize("arm", ["paper_arm", "panda"])
def test_random_homes_converge_on_the_line_within_every_bound(arm: str) -> None:
    robot = qpik.robots.BUILTIN[arm]()
    # k is the null-space gain [rad/s per m³/rad]: w is ~3e-4 m³ on the paper arm, ~0.05 on
    # the Panda, so the same joint-speed share of ∇w needs a ~100x smaller gain there
    k = 300.0 if arm == "paper_arm" else 1.0
    ctrl = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01))
    checked = 0
    for q0, x_start in random_moves(robot, np.random.default_rng(12), 6, 0.4):
        motion = ColdStart(ctrl, x_start, nullspace_gain=k, q=q0)
        assert motion.plan is not None
        if not motion.plan.feasible:  # the joint-space fallback: covered by the time-cap test
            continue
        qs, vs, outs, h = run(motion, q0)
        check_move(robot, q0, x_start, motion, qs, vs, outs, h, jerk=False)
        checked += 1
        if checked == 2:
            break
    assert checked == 2


class CollapsingScale:
    """A controller whose task scale collapses to 1e-6 wherever the feed-forward is small."""

    def __init__(self, inner: QPController) -> None:
        self.inner = inner
        self.robot, self.config, self.limits = inner.robot, inner.config, inner.limits
        self.box = inner.box

    def step(self, *args, u_scalable=None, **kw):  # type: ignore[no-untyped-def]
        res = self.inner.step(*args, u_scalable=u_scalable, **kw)
        if u_scalable is not None and np.linalg.norm(u_scalable) < 1e-4:
            return dataclasses.replace(res, scale=1e-6)
        return res


def test_a_collapsing_scale_near_the_end_does_not_hold_the_clock() -> None:
    robot = qpik.robots.paper_arm()
    q0, x_start = np.full(5, 0.5), np.array([0.070, 0.030, 0.060])
    inner = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01))
    motion = ColdStart(CollapsingScale(inner), x_start, q=q0)
    qs, vs, outs, h = run(motion, q0)
    assert any(o.scale == 1e-6 for o in outs[:h])  # the stub did collapse the scale
    check_move(robot, q0, x_start, motion, qs, vs, outs, h, jerk=False)
    assert h * DT <= motion.duration + NO_STALL


def test_retarget_mid_move_stays_bounded_and_converges() -> None:
    robot = qpik.robots.paper_arm()
    q0, x_start = np.full(5, 0.5), np.array([0.070, 0.030, 0.060])
    x_new = np.array([0.060, -0.020, 0.080])
    ctrl = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01))
    motion = ColdStart(ctrl, x_start, q=q0)
    at = int(0.4 * motion.duration / DT)
    qs, vs, outs, h = run(motion, q0, events={at: lambda m: m.retarget(x_new)})
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    counts.pop("jerk")
    assert all(c == 0 for c in counts.values()), counts
    assert np.max(np.abs(vs[at - 1])) > 0.1  # it was moving when retargeted
    assert outs[h].status is MotionStatus.CONVERGED
    assert np.linalg.norm(robot.position(qs[h]) - x_new) < 1e-4
    # the new line starts where the arm came to rest and is held to 0.01 mm
    assert motion.q_home is not None
    k0 = next(k for k in range(at, h) if np.allclose(qs[k], motion.q_home, atol=0.0))
    x = np.array([robot.position(q) for q in qs[k0 : h + 1]])
    assert segment_distance(x, robot.position(motion.q_home), x_new).max() <= LINE_TOL


def test_stop_brakes_to_rest_inside_the_bounds() -> None:
    robot = qpik.robots.paper_arm()
    q0, x_start = np.full(5, 0.5), np.array([0.070, 0.030, 0.060])
    # the jerk bound off: the stop's duration below is the acceleration-limited one
    ctrl = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01, use_jerk=False))
    motion = ColdStart(ctrl, x_start, q=q0)
    q, v, a = q0.copy(), np.zeros(5), np.zeros(5)
    qs, vs = [q.copy()], []
    for k in range(1200):
        if k == 500:
            motion.stop()
        out = motion.step(q, v, a_prev=a)
        a, v = (out.v - v) / DT, out.v
        q = q + v * DT
        qs.append(q.copy())
        vs.append(v.copy())
    vs_arr = np.array(vs)
    counts = joint_limit_violations(np.array(qs), vs_arr, robot.limits, DT)
    counts.pop("jerk")
    assert all(c == 0 for c in counts.values()), counts
    assert out.phase is MotionPhase.STOPPING and out.status is MotionStatus.STOPPED
    # braking at a_max on the fastest joint needs |v| / a_max; 10 ms for rounding
    t_stop = np.max(np.abs(vs_arr[499])) / robot.limits.a_max.min() + 0.01
    rest = next(k for k in range(500, 1200) if not np.any(vs_arr[k]))
    assert (rest - 500) * DT <= t_stop
    assert not np.any(vs_arr[rest:])


def test_time_cap_binds_the_line_and_the_joint_fallback() -> None:
    robot = qpik.robots.paper_arm()
    homes = np.random.default_rng(7).uniform(-np.pi / 2, np.pi / 2, (8, 5))
    opts = ColdStartConfig(time_cap=0.2)
    x_start = [0.070, 0.030, 0.060]
    line = qpik.cold_start(robot, np.full(5, 0.5), x_start, options=opts)
    assert line.status is qpik.ColdStartStatus.TIME_CAPPED and line.duration <= 0.2 + DT
    # home 4 of that seed: the line cannot be held inside ±π, a joint-space move runs instead
    joint = qpik.cold_start(robot, homes[4], x_start, options=opts)
    assert joint.info["fallback"] == "joint_space_min_jerk"
    assert joint.status is qpik.ColdStartStatus.TIME_CAPPED and joint.duration <= 0.2 + DT
    panda = qpik.robots.panda()
    q0, x_far = next(random_moves(panda, np.random.default_rng(3), 1, 0.4))
    capped = qpik.cold_start(panda, q0, x_far, options=opts)
    assert capped.info["segment_duration"] > 0.2  # the plan needs longer than the cap
    assert capped.status is qpik.ColdStartStatus.TIME_CAPPED and capped.duration <= 0.2 + DT


def test_tracking_after_the_handover_follows_the_trajectory() -> None:
    robot = qpik.robots.paper_arm()
    q0 = np.full(5, 0.5)
    ellipse = Ellipse([0.070, 0.030, 0.060], [0.020, 0.010], [1, 0, 0], [0, 1, 0], 5.0)
    ctrl = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01))
    motion = ColdStart(ctrl, ellipse.position(0.0), trajectory=ellipse, ramp_time=0.5, q=q0)
    qs, vs, outs, h = run(motion, q0, steps_after=800)
    phases = [o.phase for o in outs[h:]]
    assert phases[0] is MotionPhase.HANDOVER and phases[-1] is MotionPhase.TRACKING
    assert phases.index(MotionPhase.TRACKING) == 500  # the 0.5 s ramp, at 1 ms
    err = [np.linalg.norm(robot.position(qs[k]) - outs[k].reference) for k in range(h, len(outs))]
    assert max(err) < 1e-4  # within 0.1 mm of the warped ellipse
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    counts.pop("jerk")
    assert all(c == 0 for c in counts.values()), counts


def test_bad_input_is_rejected_before_any_state_changes() -> None:
    robot = qpik.robots.paper_arm()
    ctrl = QPController(robot, ControllerConfig(dt=DT))
    with pytest.raises(InvalidInputError, match="start"):
        ColdStart(ctrl, [0.1, 0.2])
    with pytest.raises(InvalidInputError, match="speed_fraction"):
        ColdStart(ctrl, [0.07, 0.03, 0.06], speed_fraction=1.5)
    with pytest.raises(InvalidInputError, match="handover"):
        ColdStart(ctrl, [0.07, 0.03, 0.06], handover="jump")
    with pytest.raises(InvalidInputError, match="trajectory"):
        ColdStart(ctrl, [0.07, 0.03, 0.06], trajectory=object())  # type: ignore[arg-type]
    motion = ColdStart(ctrl, [0.07, 0.03, 0.06])
    with pytest.raises(InvalidInputError, match="v_prev"):
        motion.step(np.full(5, 0.5), np.zeros(4))
    assert motion.plan is None and motion.phase is MotionPhase.COLD_START


def test_a_mujoco_model_of_the_arm_is_driven_the_same_way() -> None:
    """The robot interface, not the DH class: the paper arm as a MuJoCo model."""
    pytest.importorskip("mujoco")
    from qpik.robots.mujoco import MujocoRobot

    robot = MujocoRobot.from_chain(qpik.robots.paper_arm())
    q0, x_start = np.full(5, 0.5), np.array([0.070, 0.030, 0.060])
    motion = ColdStart(QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01)), x_start)
    qs, vs, outs, h = run(motion, q0)
    check_move(robot, q0, x_start, motion, qs, vs, outs, h, jerk=False)
