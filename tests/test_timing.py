"""Time-optimal path timing (docs/design.md §11) against ``toppra``, the independent reference.

Every plan is checked on its own dense samples with the chain rule ``q̇ = q' ṡ``,
``q̈ = q' s̈ + q'' ṡ²`` (and finite differences of ``q(s(t))`` and of ``q̈``), not by restating
the planner's formulas.
"""

from __future__ import annotations

import numpy as np
import pytest
import toppra
import toppra.algorithm
import toppra.constraint
from scipy.interpolate import CubicSpline

from qpik.cold_start import LINE_MARGIN, limit_aware_ik
from qpik.errors import InvalidInputError
from qpik.motion import timing
from qpik.motion.timing import PathTiming, TimingStatus, time_optimal
from qpik.robots import DHChain, paper_arm

toppra.setup_logging("ERROR")

ROBOT = paper_arm()
Q_HOME = np.full(5, 0.5)  # [rad]
X_START = np.array([0.070, 0.030, 0.060])  # [m]
GRID = 1000  # grid intervals of both planners
#: duration agreement with toppra: both discretise the same problem on 1000 intervals; their
#: durations converge to the continuous optimum at O(Δ) (toppra: 0.7131 s at 100 intervals,
#: 0.7124 s at 1000 and 2000 on the default move), well inside 1 %
DURATION_RTOL = 0.01
#: the plan meets the limits at each interval's ends and middle (or every smoothed check
#: sample); between them the chain-rule acceleration is a smooth function of s that can bulge by
#: O(Δ²): 0.5 % covers it on 20 001 samples
LIMIT_RTOL = 5e-3
#: the jerk is checked by finite differences of the sampled q̈, which average over a sample
#: spacing: 2 %
JERK_RTOL = 2e-2


def line_joint_path(
    robot: DHChain, q_home: np.ndarray, x_target: np.ndarray, points: int = 128
) -> tuple[CubicSpline, float]:
    """``(CubicSpline q(s), L)`` of the straight line ``x(q_home) → x_target`` [m]: limit-aware
    IK continuation at ``points + 1`` points, each seeded with the previous one (as the cold
    start plans its line)."""
    x0 = robot.position(q_home)
    length = float(np.linalg.norm(x_target - x0))
    s = np.linspace(0.0, length, points + 1)
    qs, q = [q_home], q_home
    for sk in s[1:]:
        x = x0 + sk * (x_target - x0) / length
        q, err, _ = limit_aware_ik(robot, x, q, max_iterations=50, margin=LINE_MARGIN)
        assert err < 1e-6
        qs.append(q)
    return CubicSpline(s, np.array(qs)), length


def random_path(
    rng: np.random.Generator,
) -> tuple[CubicSpline, float, np.ndarray, np.ndarray, np.ndarray]:
    """A random joint path (cubic spline through 3–7 waypoints, 2–7 joints) and random limits."""
    n, k = int(rng.integers(2, 8)), int(rng.integers(3, 8))
    length = rng.uniform(0.05, 0.5)  # [m]
    spline = CubicSpline(np.linspace(0.0, length, k), rng.normal(0.0, 0.6, (k, n)))
    v = rng.uniform(0.5, 2.0, n)  # [rad/s]
    a = rng.uniform(2.0, 20.0, n)  # [rad/s²]
    j = rng.uniform(200.0, 2000.0, n)  # [rad/s³]
    return spline, length, v, a, j


def toppra_duration(
    spline: CubicSpline, v: np.ndarray, a: np.ndarray, sdot_start: float = 0.0
) -> float | None:
    """toppra's time-optimal duration [s] of the same path (its own spline through the knots)."""
    path = toppra.SplineInterpolator(spline.x, spline(spline.x))
    constraints = [
        toppra.constraint.JointVelocityConstraint(v),
        toppra.constraint.JointAccelerationConstraint(a),
    ]
    grid = np.linspace(spline.x[0], spline.x[-1], GRID + 1)
    algo = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid)
    traj = algo.compute_trajectory(sdot_start, 0.0)
    return None if traj is None else float(traj.duration)


def peak_ratios(
    plan: PathTiming,
    spline: CubicSpline,
    v: np.ndarray,
    a: np.ndarray,
    j: np.ndarray | None = None,
) -> np.ndarray:
    """Largest ``|q̇|/v``, ``|q̈|/a`` (chain rule) and ``|Δq̈/Δt|/j`` on 20 001 samples; also
    checks ``s, ṡ, s̈`` against each other by finite differences and the joint velocity against
    the finite difference of ``q(s(t))``."""
    t = np.linspace(0.0, plan.duration, 20001)
    s, sd, sdd = plan.sample(t)
    dt = t[1] - t[0]
    scale = max(float(np.max(sd)), 1e-9)
    np.testing.assert_allclose(np.diff(s) / dt, (sd[1:] + sd[:-1]) / 2, atol=2e-3 * scale)
    d1, d2 = spline(s, 1), spline(s, 2)
    qd = d1 * sd[:, None]
    qdd = d1 * sdd[:, None] + d2 * (sd**2)[:, None]
    qd_fd = np.diff(spline(s), axis=0) / dt
    np.testing.assert_allclose(qd_fd, (qd[1:] + qd[:-1]) / 2, atol=2e-3 * float(np.max(v)))
    ratios = [np.max(np.abs(qd) / v), np.max(np.abs(qdd) / a), 0.0]
    if j is not None:
        ratios[2] = np.max(np.abs(np.diff(qdd, axis=0)) / dt / j)
    return np.array(ratios)


def test_default_move_is_as_fast_as_toppra_and_within_the_limits() -> None:
    spline, length = line_joint_path(ROBOT, Q_HOME, X_START)
    lim = ROBOT.limits
    reference = toppra_duration(spline, lim.v_max, lim.a_max)
    assert reference is not None
    plan = time_optimal(spline, length, lim.v_max, lim.a_max, grid=GRID)
    assert plan.status is TimingStatus.OK
    assert plan.duration == pytest.approx(reference, rel=DURATION_RTOL)
    assert np.all(peak_ratios(plan, spline, lim.v_max, lim.a_max)[:2] <= 1.0 + LIMIT_RTOL)
    # with the jerk limit: the switching points take a few a_max/j_max (10 ms) more
    smooth = time_optimal(spline, length, lim.v_max, lim.a_max, j_max=lim.j_max, grid=GRID)
    a_over_j = float(np.max(lim.a_max / lim.j_max))  # [s]
    assert reference <= smooth.duration <= reference * (1 + DURATION_RTOL) + 4 * a_over_j
    r = peak_ratios(smooth, spline, lim.v_max, lim.a_max, lim.j_max)
    assert np.all(r[:2] <= 1.0 + LIMIT_RTOL) and r[2] <= 1.0 + JERK_RTOL
    # it is a time-optimal plan: some limit is reached (within the tolerance)
    assert max(peak_ratios(plan, spline, lim.v_max, lim.a_max)[:2]) >= 1.0 - LIMIT_RTOL


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_paths_match_toppra(seed: int) -> None:
    spline, length, v, a, j = random_path(np.random.default_rng(seed))
    reference = toppra_duration(spline, v, a)
    assert reference is not None
    plan = time_optimal(spline, length, v, a, grid=GRID)
    assert plan.duration == pytest.approx(reference, rel=DURATION_RTOL)
    assert np.all(peak_ratios(plan, spline, v, a)[:2] <= 1.0 + LIMIT_RTOL)
    smooth = time_optimal(spline, length, v, a, j_max=j, grid=GRID)
    assert reference <= smooth.duration <= reference * (1 + DURATION_RTOL) + 4 * np.max(a / j)
    r = peak_ratios(smooth, spline, v, a, j)
    assert np.all(r[:2] <= 1.0 + LIMIT_RTOL) and r[2] <= 1.0 + JERK_RTOL
    # the margin is a share of the limits: the same as toppra under the lowered limits
    half = time_optimal(spline, length, v, a, grid=GRID, margin=0.5)
    assert half.duration == pytest.approx(toppra_duration(spline, 0.5 * v, 0.5 * a), rel=0.01)


@pytest.mark.parametrize("seed", [0, 1])
def test_moving_start_matches_toppra(seed: int) -> None:
    spline, length, v, a, j = random_path(np.random.default_rng(seed))
    # half the largest path speed the joint velocity limits allow at s = 0
    sd0 = 0.5 * float(np.min(v / np.maximum(np.abs(spline(0.0, 1)), 1e-12)))
    reference = toppra_duration(spline, v, a, sdot_start=sd0)
    assert reference is not None
    plan = time_optimal(spline, length, v, a, grid=GRID, sdot_start=sd0)
    assert plan.status is TimingStatus.OK
    assert plan.duration == pytest.approx(reference, rel=DURATION_RTOL)
    s0, sd_0, _ = plan.sample(0.0)
    assert s0 == 0.0 and sd_0 == pytest.approx(sd0, rel=1e-12)
    assert np.all(peak_ratios(plan, spline, v, a)[:2] <= 1.0 + LIMIT_RTOL)
    # smoothed: starts at (0, sd0, 0), at constant speed as before the replan; best effort on
    # the limits (no final time scaling, which would change the start speed)
    smooth = time_optimal(spline, length, v, a, j_max=j, grid=GRID, sdot_start=sd0)
    assert smooth.sample(0.0) == pytest.approx((0.0, sd0, 0.0), abs=1e-12)
    assert smooth.sample(smooth.duration) == pytest.approx((length, 0.0, 0.0), abs=1e-6)
    assert np.all(peak_ratios(smooth, spline, v, a)[:2] <= 1.02)


def test_a_start_too_fast_to_stop_is_clamped() -> None:
    spline, length, v, a, _ = random_path(np.random.default_rng(5))
    assert toppra_duration(spline, v, a, sdot_start=100.0) is None  # toppra: uncontrollable
    plan = time_optimal(spline, length, v, a, grid=GRID, sdot_start=100.0)
    assert plan.status is TimingStatus.START_CLAMPED
    assert 0.0 < plan.sdot_start < 100.0
    assert plan.sample(0.0)[1] == pytest.approx(plan.sdot_start)
    assert np.all(peak_ratios(plan, spline, v, a)[:2] <= 1.0 + LIMIT_RTOL)


def test_sampling_interface() -> None:
    spline, length, v, a, j = random_path(np.random.default_rng(6))
    for plan in (
        time_optimal(spline, length, v, a, grid=200),
        time_optimal(spline, length, v, a, j_max=j, grid=200),
    ):
        assert plan.sample(0.0)[:2] == pytest.approx((0.0, 0.0), abs=1e-12)
        end = plan.sample(plan.duration)
        assert end[0] == pytest.approx(length, abs=1e-9) and end[1] == pytest.approx(0.0, abs=1e-6)
        assert plan.sample(-1.0)[:2] == plan.sample(0.0)[:2]  # clipped to [0, T]
        assert plan.sample(plan.duration + 1.0) == plan.sample(plan.duration)
        assert all(isinstance(x, float) for x in plan.sample(0.3 * plan.duration))
        t = np.linspace(0.0, plan.duration, 501)
        s, sd, _ = plan.sample(t)
        assert s.shape == (501,) and np.all(np.diff(s) >= -1e-15)
        # ṡ(s) agrees with ṡ(t) at the same s (1 % of the top speed: table interpolation)
        np.testing.assert_allclose(plan.sdot(s), sd, atol=1e-2 * np.max(sd))
        assert plan.s_grid.shape == plan.sdot_grid.shape == plan.t_grid.shape == (201,)
        assert np.all(plan.sdot_grid <= plan.sdot_limit * (1 + 1e-9))
        # the bang-bang plan starts at full acceleration, the smoothed one from zero
        assert (plan.sample(0.0)[2] == 0.0) == (plan.smoothing > 0.0)
    # a tuple of callables gives the same plan as the spline
    funcs = (spline, spline.derivative(1), spline.derivative(2))
    same = time_optimal(funcs, length, v, a, grid=200)
    assert same.duration == pytest.approx(time_optimal(spline, length, v, a, grid=200).duration)


def test_invariants_on_random_inputs() -> None:
    """Seeded random paths, limits (jerk from loose to so tight that the smoothing is capped)
    and start speeds (up to past the controllable one): no NaN, ``s`` from 0 to ``L`` without
    going back, ``ṡ ≥ 0``, at rest at ``T``, the requested start unless reported clamped."""
    rng = np.random.default_rng(11)
    for _ in range(24):
        spline, length, v, a, j = random_path(rng)
        j_max = None if rng.uniform() < 0.3 else j * 10.0 ** rng.uniform(-3.0, 2.0)
        sd0 = (
            0.0
            if rng.uniform() < 0.3
            else rng.uniform(0.0, 2.0)
            * float(np.min(v / np.maximum(np.abs(spline(0.0, 1)), 1e-12)))
        )
        plan = time_optimal(spline, length, v, a, j_max=j_max, grid=100, sdot_start=sd0)
        t = np.linspace(0.0, plan.duration, 2001)
        s, sd, sdd = plan.sample(t)
        assert np.all(np.isfinite(s) & np.isfinite(sd) & np.isfinite(sdd))
        assert np.isfinite(plan.duration) and plan.duration > 0.0
        assert np.all(np.diff(s) >= -1e-15) and np.all(sd >= 0.0)
        assert s[0] == 0.0 and s[-1] == pytest.approx(length, abs=1e-9 * length)
        assert sd[-1] == pytest.approx(0.0, abs=1e-6 * max(1.0, float(np.max(sd))))
        if plan.status is TimingStatus.OK:
            assert sd[0] == pytest.approx(sd0, rel=1e-9, abs=1e-12)
        else:
            assert plan.status is TimingStatus.START_CLAMPED and sd[0] < sd0


def test_plain_python_passes_give_the_compiled_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    """The backward and forward passes are one source, compiled (numba) or plain Python."""
    spline, length, v, a, _ = random_path(np.random.default_rng(7))
    compiled = time_optimal(spline, length, v, a, grid=100)
    for name in ("controllable", "forward"):
        monkeypatch.setattr(timing, name, getattr(timing, name).py_func)
    plain = time_optimal(spline, length, v, a, grid=100)
    np.testing.assert_allclose(plain.sdot_grid, compiled.sdot_grid, rtol=1e-12, atol=1e-15)
    assert plain.duration == pytest.approx(compiled.duration, rel=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"length": 0.0}, "length"),
        ({"grid": 1}, "grid"),
        ({"v_max": np.ones(3)}, "v_max"),
        ({"a_max": -np.ones(2)}, "a_max"),
        ({"j_max": np.zeros(2)}, "j_max"),
        ({"margin": 0.0}, "margin"),
        ({"sdot_start": -0.1}, "sdot_start"),
        ({"path": 3.0}, "path"),
    ],
)
def test_bad_input_names_the_field(kwargs: dict, field: str) -> None:
    spline = CubicSpline([0.0, 0.5, 1.0], [[0.0, 0.0], [0.3, -0.2], [0.5, 0.1]])
    args = {"path": spline, "length": 1.0, "v_max": np.ones(2), "a_max": np.ones(2)}
    with pytest.raises(InvalidInputError, match=field):
        time_optimal(**{**args, **kwargs})


def test_benchmark_default_move_row() -> None:
    """The benchmark's row of the default move: both planners on the cold start's own joint
    path, and the executed move of the cold start within 1.1x toppra's duration."""
    from experiments.timing_vs_toppra import one_case, summarise, table_markdown

    row = one_case(ROBOT, Q_HOME, X_START)
    assert row["feasible"] and row["ratio"] == pytest.approx(1.0, abs=DURATION_RTOL)
    assert 1.0 <= row["ratio_jerk"] <= 1.05
    assert row["ratio_sync"] <= 1.1 and row["executed"]["status"] == "converged"
    assert not any(row["executed"]["violations"].values())
    assert max(row["dense_peaks"]) <= 1.0 + LIMIT_RTOL
    assert max(row["dense_peaks_jerk"][:2]) <= 1.0 + LIMIT_RTOL
    assert row["dense_peaks_jerk"][2] <= 1.0 + JERK_RTOL
    assert "paper_arm" in table_markdown({"paper_arm": summarise([row])})


@pytest.mark.parametrize("seed", [0, 1])
def test_spline_evaluator_is_the_spline_bit_for_bit(seed: int) -> None:
    """The per-cycle joint reference evaluates the planned spline without scipy's call: the
    same value and slope, bit for bit, inside, at the knots, and extrapolated either side."""
    from qpik.motion.planner import spline_at, spline_evaluator

    plain = getattr(spline_at, "py_func", spline_at)  # the same source, uncompiled

    rng = np.random.default_rng(seed)
    for _ in range(20):
        m = int(rng.integers(2, 30))
        x = np.sort(rng.uniform(0.0, 0.3, m)) + np.arange(m) * 1e-3
        spline = CubicSpline(x, rng.normal(size=(m, 7)))
        at = spline_evaluator(spline)
        for s in np.concatenate([rng.uniform(x[0] - 0.05, x[-1] + 0.05, 40), x]):
            q, dq = at(float(s))
            np.testing.assert_array_equal(q, spline(s))
            np.testing.assert_array_equal(dq, spline(s, 1))
            knots, coef = spline.x, np.ascontiguousarray(np.moveaxis(spline.c, 1, 0))
            for got, want in zip(plain(knots, coef, float(s)), (q, dq), strict=True):
                np.testing.assert_array_equal(got, want)
