"""Cold start: the paper's static procedure and the bounded motion (docs/design.md §6).

The motion requirements are checked on the default paper scenario (|q̇| <= 1 rad/s,
|q̈| <= 10 rad/s², dt = 1 ms, motion mode) without and with sensor noise.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import joint_limit_violations, short_scenario

import qpik
from qpik.cold_start import (
    ColdStartStatus,
    line_joint_path,
    nullspace_envelope,
    static_cold_start,
)
from qpik.errors import InvalidInputError
from qpik.robots import paper_arm
from qpik.sim.log import Phase
from qpik.sim.metrics import check_limits, compute_metrics
from qpik.sim.simulate import simulate
from qpik.trajectory import segment_distance

ROBOT = paper_arm()
Q_HOME = np.full(5, 0.5)  # [rad]
X_START = np.array([0.070, 0.030, 0.060])  # [m]
EPS = 1e-4  # [m], the paper's 0.1 mm


# ------------------------------------------------------------------------------- static mode
def test_static_mode_reproduces_the_paper_procedure() -> None:
    r = static_cold_start(ROBOT, Q_HOME, X_START)
    assert r.status is ColdStartStatus.CONVERGED and r.converged
    assert 1 <= r.iterations <= 20
    assert r.errors.shape == (r.iterations + 1,)
    assert r.errors[0] == pytest.approx(np.linalg.norm(X_START - ROBOT.position(Q_HOME)))
    assert np.all(np.diff(r.errors) < 0)  # monotone, as the paper states
    assert r.final_error < EPS
    assert np.linalg.norm(ROBOT.position(r.q_star) - X_START) == pytest.approx(r.final_error)
    assert r.w_before == pytest.approx(ROBOT.manipulability(Q_HOME))
    assert r.w_after == pytest.approx(ROBOT.manipulability(r.q_star))
    assert r.q_history is not None and r.q_history.shape == (r.iterations + 1, 5)
    np.testing.assert_array_equal(r.q_history[-1], r.q_star)
    assert r.duration == 0.0 and r.mode == "static"
    same = qpik.cold_start(ROBOT, Q_HOME, X_START, mode="static")
    np.testing.assert_allclose(same.q_star, r.q_star)


def test_static_mode_hard_cap_and_unreachable_target() -> None:
    capped = static_cold_start(ROBOT, Q_HOME, X_START, max_iterations=1)
    assert capped.status is ColdStartStatus.ITERATION_CAPPED and capped.iterations == 1
    far = static_cold_start(ROBOT, Q_HOME, [0.3, 0.0, 0.0])  # beyond the 135 mm reach
    assert far.status is ColdStartStatus.ITERATION_CAPPED and far.iterations == 20
    assert np.all(np.isfinite(far.q_star))


def test_cold_start_rejects_bad_input() -> None:
    with pytest.raises(InvalidInputError, match="q_home"):
        qpik.cold_start(ROBOT, np.full(5, np.nan), X_START, mode="static")
    with pytest.raises(InvalidInputError, match="mode"):
        qpik.cold_start(ROBOT, Q_HOME, X_START, mode="teleport")
    with pytest.raises(InvalidInputError, match="max_iterations"):
        static_cold_start(ROBOT, Q_HOME, X_START, max_iterations=0)


# ------------------------------------------------------------------------------- motion mode
def test_plan_is_timed_from_the_bounds() -> None:
    from qpik.motion import time_optimal_line

    lim = ROBOT.limits
    plan = time_optimal_line(
        ROBOT, Q_HOME, X_START, limits=lim, speed_fraction=1.0, min_duration=1e-3
    )
    assert plan.facts["segment_length"] == pytest.approx(
        np.linalg.norm(X_START - ROBOT.position(Q_HOME))
    )
    assert plan.facts["planning_ik_residual"] < 1e-6 and plan.feasible and plan.reason == ""
    # the planned joint path (finite differences over the time grid) stays within v_max and
    # a_max (1 % for the spline/grid discretisation), and within the position limits
    assert plan.joint_reference is not None
    ts = np.linspace(0.0, plan.duration, 2001)
    q = np.array([plan.joint_reference(float(t))[0] for t in ts])
    qd = np.diff(q, axis=0) / np.diff(ts)[:, None]
    assert np.max(np.abs(qd)) <= 1.01
    assert np.max(np.abs(np.diff(qd, axis=0)) / np.diff(ts)[1:, None]) <= 10.0 * 1.01
    assert np.all(np.abs(q) <= np.pi)
    # the reference starts at the home position, ends at the start, and moves along the line
    x = np.array([plan.timing.sample(float(t)).position for t in ts])
    np.testing.assert_allclose(x[0], ROBOT.position(Q_HOME), atol=1e-12)
    np.testing.assert_allclose(x[-1], X_START, atol=1e-9)
    assert segment_distance(x, ROBOT.position(Q_HOME), X_START).max() < 1e-12
    # time-optimal: never slower than one speed (the slowest point's) over the whole segment;
    # a smaller share of the limits takes longer
    assert plan.duration <= plan.facts["uniform_timing_duration"]
    slower = time_optimal_line(
        ROBOT, Q_HOME, X_START, limits=lim, speed_fraction=0.5, min_duration=1e-3
    )
    assert slower.duration > plan.duration
    assert nullspace_envelope(0.0, True) == 0.0 and nullspace_envelope(1.0, True) == 0.0
    assert nullspace_envelope(0.5, True) == 1.0 and nullspace_envelope(1.0, False) == 1.0


def test_a_zero_length_move_is_already_there() -> None:
    """The arm already at the start: a plan at rest for one period, and the move converges at
    once, without a command."""
    from qpik.config import ControllerConfig
    from qpik.controller import QPController
    from qpik.motion import ColdStart, MotionPhase, MotionStatus, time_optimal_line

    x0 = ROBOT.position(Q_HOME)
    plan = time_optimal_line(
        ROBOT, Q_HOME, x0, limits=ROBOT.limits, speed_fraction=1.0, min_duration=1e-3
    )
    assert plan.feasible and plan.duration == 1e-3 and plan.joint_reference is None
    np.testing.assert_array_equal(plan.timing.sample(0.5).position, x0)
    motion = ColdStart(QPController(ROBOT, ControllerConfig(scale_weight=0.01)), x0, q=Q_HOME)
    q, v = Q_HOME.copy(), np.zeros(5)
    for _ in range(3):
        out = motion.step(q, v)
        v = out.v
        q = q + v * 1e-3
    assert motion.status is MotionStatus.CONVERGED and out.phase is MotionPhase.HANDOVER
    assert np.linalg.norm(ROBOT.position(q) - x0) < 1e-9


@pytest.mark.parametrize("which", ["default_log_noiseless", "default_log"])
def test_motion_on_the_default_scenario_respects_every_joint_bound(which, request) -> None:  # type: ignore[no-untyped-def]
    """Zero samples over any position/velocity/acceleration bound, commanded or actual, over the
    whole run (so including the handover), and the velocity jump there <= a_max dt."""
    log = request.getfixturevalue(which)
    assert log.info["cold_start_status"] == "converged"
    report = check_limits(log, ROBOT)
    for source in ("commanded", "actual"):
        for quantity in ("position", "velocity", "acceleration"):
            assert report.counts[f"{quantity}_{source}"] == 0, (which, quantity, source)
    h = log.handover_index
    assert 0 < h < log.n_steps and log.phase[h - 1] == Phase.COLD_START
    assert log.phase[h] == Phase.TRACKING
    jump = np.abs(log.v_cmd[h] - log.v_cmd[h - 1])
    assert np.all(jump <= ROBOT.limits.a_max * log.dt * (1 + 1e-9))


def test_motion_without_noise_stays_on_the_segment_and_converges(default_log_noiseless) -> None:  # type: ignore[no-untyped-def]
    log = default_log_noiseless
    m = compute_metrics(log, ROBOT)
    assert m.max_path_deviation <= EPS  # ≤ 0.1 mm from the straight segment
    assert log.info["cold_start_final_error"] < EPS
    assert m.sync_time is not None and m.sync_time <= log.handover_time + 0.5
    assert m.tracking_max_true < EPS  # converged to < 0.1 mm and stays there
    assert log.info["w_after"] > log.info["w_before"]  # the null-space term raised w
    assert m.total_over_limits == 0  # jerk too (j_max = 1000 rad/s³, use_jerk), not only v, a


def test_motion_with_noise_converges(default_log) -> None:  # type: ignore[no-untyped-def]
    m = compute_metrics(default_log, ROBOT)
    assert m.sync_time is not None
    assert m.tracking_max_true < EPS
    # the 5 ms actuator lag at the full acceleration takes the arm ~0.1 mm off the line near its
    # end without noise (the deviation scales with the lag); the noise reaches the path only
    # through the filtered estimate and adds a small share of it
    assert m.max_path_deviation < 1.5 * EPS


def test_saturated_motion_slows_down_on_the_line() -> None:
    """A timing planned for v_max = 1 rad/s executed under v_max = 0.5 rad/s: the QP's scale
    variable slows the path (s < 1) and the end effector stays on the segment."""
    from qpik.config import ControllerConfig
    from qpik.controller import QPController
    from qpik.motion import ColdStart, MotionPhase, MotionStatus, time_optimal_line

    def fast_plan(robot, q, x, *, limits, speed_fraction, min_duration):  # type: ignore[no-untyped-def]
        del limits, speed_fraction  # plan for the arm's own limits, at 100 %
        return time_optimal_line(
            robot, q, x, limits=ROBOT.limits, speed_fraction=1.0, min_duration=min_duration
        )

    cfg = ControllerConfig(scale_weight=0.01, limits={"v_max": 0.5})
    motion = ColdStart(QPController(ROBOT, cfg), X_START, planner=fast_plan, q=Q_HOME)
    q, v, a = Q_HOME.copy(), np.zeros(5), np.zeros(5)
    qs, vs, scales = [q], [], []
    while (out := motion.step(q, v, a_prev=a)).phase is MotionPhase.COLD_START:
        a, v = (out.v - v) / 1e-3, out.v
        q = q + v * 1e-3
        qs.append(q)
        vs.append(v)
        scales.append(out.scale)
    assert out.status is MotionStatus.CONVERGED
    assert min(scales) < 0.95  # it did slow down
    assert motion.plan is not None and len(vs) * 1e-3 > motion.plan.duration
    x = np.array([ROBOT.position(qk) for qk in qs])
    assert segment_distance(x, ROBOT.position(Q_HOME), X_START).max() <= EPS
    tight = ROBOT.limits.with_overrides(v_max=0.5)
    counts = joint_limit_violations(np.array(qs), np.array(vs), tight, 1e-3)
    assert counts["velocity"] == counts["acceleration"] == 0


def test_time_cap_gives_a_status_and_the_run_continues() -> None:
    sc = short_scenario(cold_start={"time_cap": 0.2}, plant={"noise_std": 0.0})
    log = simulate(sc)
    assert log.info["cold_start_status"] == "time_capped"
    assert log.handover_index == 200
    assert check_limits(log, ROBOT).counts["velocity_commanded"] == 0
    assert np.all(np.isfinite(log.q_cmd))


def test_linear_handover_option() -> None:
    """The paper's linear interpolation of λ and k at the handover: bounds still hold."""
    sc = short_scenario(cold_start={"handover": "linear", "blend_time": 0.1})
    log = simulate(sc)
    counts = check_limits(log, ROBOT).counts
    assert all(
        counts[f"{q}_{s}"] == 0
        for q in ("velocity", "acceleration")
        for s in ("commanded", "actual")
    )
    h = log.handover_index
    assert np.all(np.abs(log.v_cmd[h] - log.v_cmd[h - 1]) <= 10.0 * 1e-3 * (1 + 1e-9))


def test_standalone_motion_cold_start_returns_its_motion() -> None:
    r = qpik.cold_start(ROBOT, Q_HOME, X_START, mode="motion")
    assert r.converged and r.mode == "motion"
    assert r.q_history is not None and r.v_history is not None
    assert r.q_history.shape == (r.iterations + 1, 5) and r.v_history.shape == (r.iterations, 5)
    np.testing.assert_allclose(np.diff(r.q_history, axis=0), r.v_history * 1e-3, atol=1e-15)
    assert r.duration == pytest.approx(r.iterations * 1e-3)
    assert np.linalg.norm(ROBOT.position(r.q_star) - X_START) < EPS
    assert r.errors.shape == (r.iterations + 1,)
    counts = joint_limit_violations(r.q_history, r.v_history, ROBOT.limits, 1e-3)
    assert all(c == 0 for k, c in counts.items() if k != "jerk"), counts


# Seeded Monte Carlo homes (experiments.monte_carlo, seed 7): one-speed timing beyond the 10 s cap.
MC_HOMES = np.random.default_rng(7).uniform(-np.pi / 2, np.pi / 2, (8, 5))


def test_home_near_the_base_axis_holds_the_line() -> None:
    """MC home 3: the line passes 8 mm from the base axis, so a one-speed timing needs
    36 s (> 10 s cap). The time-optimal timing slows down only there, and the move converges on
    the line within every joint bound (noise-free, no lag: 0.1 mm)."""
    r = qpik.cold_start(ROBOT, MC_HOMES[3], X_START, mode="motion")
    assert r.status is ColdStartStatus.CONVERGED
    assert r.info["uniform_timing_duration"] > 3 * r.info["segment_duration"]
    assert r.info["segment_duration"] < 10.0
    assert abs(r.info["slowest_point"] - 0.45) < 0.05 and r.info["slowest_joint"] == 0
    x = np.array([ROBOT.position(q) for q in r.q_history])
    assert segment_distance(x, ROBOT.position(MC_HOMES[3]), X_START).max() <= EPS
    counts = joint_limit_violations(r.q_history, r.v_history, ROBOT.limits, 1e-3)
    assert all(c == 0 for k, c in counts.items() if k != "jerk"), counts


def test_infeasible_line_reports_its_status_and_falls_back_to_a_joint_move() -> None:
    """MC home 4: the limit-aware continuation of the line cannot stay inside ±π (its IK point
    at s/L ≈ 0.84 is unreachable from the branch): LINE_INFEASIBLE with the reason, then the
    documented joint-space fallback ends at the start, inside every joint bound."""
    plan = line_joint_path(ROBOT, MC_HOMES[4], X_START)
    assert not plan.feasible and "not reachable within the position limits" in plan.reason
    r = qpik.cold_start(ROBOT, MC_HOMES[4], X_START, mode="motion")
    assert r.status is ColdStartStatus.LINE_INFEASIBLE and not r.converged
    assert r.info["fallback"] == "joint_space_min_jerk" and r.info["line_infeasible_reason"]
    assert np.linalg.norm(ROBOT.position(r.q_star) - X_START) < EPS
    counts = joint_limit_violations(r.q_history, r.v_history, ROBOT.limits, 1e-3)
    assert all(c == 0 for k, c in counts.items() if k != "jerk"), counts
