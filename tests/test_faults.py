"""Fault injection beyond one step (tests/test_controller.py covers the single-step fallback).

* the strict form's stage 2 failing alone, and stage 1 failing;
* intermittent faults of every kind during closed-loop runs (weighted, strict, task scaling):
  every faulty step is a FALLBACK, no other step is, and the limits hold throughout;
* the fast-path workspaces (daqp, proxqp, osqp) recover after a failure: the next steps equal
  those of a controller that never failed;
* a sensor returning NaN/inf samples in the closed loop (isolated, bursts, the first sample);
* a solver failing on every step during a motion cold start: bounded by the hard time cap.
"""

from __future__ import annotations

import functools
from collections import Counter

import numpy as np
import pytest

import qpik
from qpik import ControllerConfig, QPController, StepStatus, check_limits
from qpik.cold_start import ColdStartStatus, static_cold_start
from qpik.sim.estimator import FusionEstimator, MeasurementEstimator
from qpik.sim.log import Phase
from qpik.sim.plant import KinematicPlant
from qpik.sim.scenario import ColdStartConfig
from qpik.sim.simulate import ClosedLoop, motion_cold_start, track
from qpik.solvers import QPOutcome
from qpik.trajectory import Ellipse, TimeWarp

ROBOT = qpik.robots.paper_arm()  # v_max 1 rad/s, a_max 10 rad/s², j_max 1000 rad/s³
DT = 1e-3  # [s]
Q0 = np.array([0.2, 0.5, 0.4, -0.3, 0.6])  # [rad]
FAULT_MODES = ("raise", "none", "nan", "inf", "outside", "found_but_none", "wrong_shape")
FAULTS_INJECTED: Counter[str] = Counter()  # reported by test_zz_report_faults


def inject(mode: str, qp) -> QPOutcome:  # type: ignore[no-untyped-def]
    """What a broken solver returns (or raises) for ``mode``."""
    FAULTS_INJECTED[mode] += 1
    if mode == "raise":
        raise RuntimeError("injected fault")
    if mode == "none":
        return QPOutcome(None, False, "injected: not found")
    if mode == "nan":
        return QPOutcome(np.full(qp.n, np.nan), True)
    if mode == "inf":
        return QPOutcome(np.full(qp.n, np.inf), True)
    if mode == "outside":  # 1e-3 rad/s beyond the box: over the 1e-6 acceptance tolerance
        return QPOutcome(qp.ub + 1e-3, True)
    if mode == "found_but_none":
        return QPOutcome(None, True)
    if mode == "wrong_shape":
        return QPOutcome(np.zeros(qp.n + 1), True)
    raise AssertionError(mode)


class FlakySolver:
    """Wraps a real solver; fails with probability ``rate`` (seeded), with a random mode."""

    def __init__(self, inner, rng: np.random.Generator, rate: float) -> None:  # type: ignore[no-untyped-def]
        self.inner, self.rng, self.rate = inner, rng, rate
        self.name = f"flaky({inner.name})"
        self.failed_last = False

    def reset(self) -> None:
        self.inner.reset()

    def solve(self, qp):  # type: ignore[no-untyped-def]
        self.failed_last = bool(self.rng.random() < self.rate)
        if self.failed_last:
            return inject(FAULT_MODES[self.rng.integers(len(FAULT_MODES))], qp)
        return self.inner.solve(qp)


class AlwaysFails:
    """A solver that fails every call with ``mode``."""

    def __init__(self, mode: str) -> None:
        self.mode, self.name = mode, f"always_{mode}"

    def reset(self) -> None:
        pass

    def solve(self, qp):  # type: ignore[no-untyped-def]
        return inject(self.mode, qp)


# ---------------------------------------------------------------------------- strict stages
@pytest.mark.parametrize("mode", FAULT_MODES)
def test_strict_stage2_failure_keeps_stage1_and_says_fallback(mode: str) -> None:
    cfg = ControllerConfig(priority="strict", nullspace_gain=50.0)
    ctrl, ref = QPController(ROBOT, cfg), QPController(ROBOT, cfg)
    ctrl._stage2 = AlwaysFails(mode)
    # from rest with a small command: stage 1 leaves stage 2 room (a stage that the levels
    # above pin to a vertex of the box has nothing to solve and is not solved)
    v_prev = np.zeros(5)
    u = np.array([3e-5, -2e-5, 4e-5])  # [m/s]
    res = ctrl.step(Q0, v_prev, u)
    assert res.status is StepStatus.FALLBACK
    assert "stage 2" in res.message
    assert res.box.contains(res.v) and np.all(np.isfinite(res.v))
    # stage 1's solution: the same task velocity as the healthy strict step (task kept)
    healthy = ref.step(Q0, v_prev, u)
    J = ROBOT.jacobian(Q0)
    np.testing.assert_allclose(J @ res.v, J @ healthy.v, atol=1e-8)


@pytest.mark.parametrize("mode", ["raise", "nan", "outside"])
def test_strict_stage1_failure_uses_the_scaled_closed_form(mode: str) -> None:
    ctrl = QPController(ROBOT, ControllerConfig(priority="strict"))
    ctrl.solver = AlwaysFails(mode)
    res = ctrl.step(Q0, np.zeros(5), np.array([0.3, -0.2, 0.4]))
    assert res.status is StepStatus.FALLBACK and "stage 2" not in res.message
    assert res.box.contains(res.v)


@pytest.mark.parametrize("mode", ["raise", "nan"])
def test_task_scaling_fault_reports_zero_scale(mode: str) -> None:
    """The fallback does not apply the scalable feed-forward, so it reports ``s = 0``."""
    ctrl = QPController(ROBOT, ControllerConfig())
    ctrl.solver = AlwaysFails(mode)
    res = ctrl.step(Q0, np.zeros(5), np.zeros(3), u_scalable=np.array([0.05, 0.0, 0.0]))
    assert res.status is StepStatus.FALLBACK and res.scale == 0.0
    assert res.box.contains(res.v)


# ---------------------------------------------------------------------- closed-loop faults
def _closed_loop_with_faults(priority: str, scaled: bool, steps: int, seed: int) -> int:
    """Run ``steps`` steps with 10 % faults per solve; assert the invariants; return faults."""
    rng = np.random.default_rng(seed)
    lim = ROBOT.limits
    ctrl = QPController(ROBOT, ControllerConfig(priority=priority, nullspace_gain=50.0, dt=DT))
    ctrl.solver = FlakySolver(ctrl.solver, rng, 0.1)
    if ctrl._stage2 is not None:
        ctrl._stage2 = FlakySolver(ctrl._stage2, rng, 0.1)
    q, v = Q0.copy(), np.zeros(5)
    faults = 0
    for k in range(steps):
        if k % 300 == 0:  # a new target, reachable or not (reach 0.135 m)
            target = rng.normal(size=3) * 0.1
        u = 20.0 * (target - ROBOT.position(q))
        # feed-forward of 0.05 m/s toward the target, scaled by the QP when the box saturates
        u_s = 0.05 * u / max(np.linalg.norm(u), 1e-9) if scaled else None
        res = ctrl.step(q, v, u, u_scalable=u_s)
        # the last solve of the step decides (a failed solve ends the step with the fallback)
        failed = ctrl.solver.failed_last or (ctrl._stage2 is not None and ctrl._stage2.failed_last)
        assert (res.status is StepStatus.FALLBACK) == failed, (k, res.status, res.message)
        faults += failed
        assert np.all(np.isfinite(res.v)) and res.box.contains(res.v), k
        assert np.all(np.abs(res.v) <= lim.v_max * (1 + 1e-12))
        assert np.all(np.abs(res.v - v) <= lim.a_max * DT * (1 + 1e-9))
        v = res.v
        q = q + v * DT
        assert np.all(q <= lim.q_max + 1e-12) and np.all(q >= lim.q_min - 1e-12), k
        ctrl.solver.failed_last = False
        if ctrl._stage2 is not None:
            ctrl._stage2.failed_last = False
    return faults


@pytest.mark.parametrize(
    ("priority", "scaled"), [("weighted", False), ("strict", False), ("weighted", True)]
)
def test_intermittent_faults_in_closed_loop_never_break_the_limits(
    priority: str, scaled: bool
) -> None:
    faults = _closed_loop_with_faults(priority, scaled, steps=1500, seed=11)
    assert faults > 100  # ~10 % of 1500 steps (per solver): the faults were really injected


class _Broken:
    """Stands for a corrupted solver workspace: every use raises."""

    def __getattr__(self, name: str):  # type: ignore[no-untyped-def]
        raise RuntimeError(f"corrupted workspace ({name})")


WORKSPACE = {"daqp": "_model", "proxqp": "_qp", "osqp": "_solver"}


def _general_path_only(monkeypatch: pytest.MonkeyPatch) -> None:
    """Run the controllers on the general path, whose solver workspaces are injected into here
    (a compiled hot path, where present, owns other workspaces; qpik.hotpath.ENABLED)."""
    try:
        import qpik.hotpath as hotpath
    except ImportError:
        return
    monkeypatch.setattr(hotpath, "ENABLED", False)


@pytest.mark.parametrize("solver", sorted(WORKSPACE))
def test_fast_path_workspace_recovers_after_a_failure(
    solver: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    _general_path_only(monkeypatch)
    cfg = ControllerConfig(solver=solver, nullspace_gain=50.0, dt=DT)
    ctrl, ref = QPController(ROBOT, cfg), QPController(ROBOT, cfg)
    rng = np.random.default_rng(3)
    q, v = Q0.copy(), np.zeros(5)
    target = np.array([0.07, 0.03, 0.06])  # [m]
    worst = 0.0
    for k in range(60):
        u = 20.0 * (target - ROBOT.position(q)) + rng.normal(size=3) * 1e-3
        if k == 20:
            setattr(ctrl.solver, WORKSPACE[solver], _Broken())  # shape unchanged: update path
            FAULTS_INJECTED["corrupted_workspace"] += 1
        res, good = ctrl.step(q, v, u), ref.step(q, v, u)
        if k == 20:
            assert res.status is StepStatus.FALLBACK and "corrupted" in res.message
        else:
            assert res.status is good.status, (k, res.status, res.message)
            if k > 20:  # rebuilt from scratch; agrees to DESIGN §4's 1e-6 rad/s solver accuracy
                worst = max(worst, float(np.max(np.abs(res.v - good.v))))
        v = good.v
        q = q + v * DT
    assert worst <= 1e-6, f"{solver}: recovered steps differ by {worst:.3e} rad/s"


@pytest.mark.parametrize("solver", ["osqp", "quadprog"])
def test_a_real_solver_raising_every_step_is_a_fallback_not_a_crash(solver: str) -> None:
    """osqp rejects an unknown setting when it sets up (inside the compiled hot path, where it
    applies), quadprog when it is called: either way the step is a FALLBACK naming it."""
    ctrl = QPController(ROBOT, ControllerConfig(solver=solver, solver_options={"bogus": 1}))
    q, v = Q0.copy(), np.zeros(5)
    for _ in range(3):
        res = ctrl.step(q, v, np.array([0.01, 0.0, 0.0]))
        FAULTS_INJECTED["solver_option"] += 1
        assert res.status is StepStatus.FALLBACK and "bogus" in res.message
        assert res.box.contains(res.v)
        v = res.v
        q = q + v * DT


# --------------------------------------------------------------------------- sensor faults
class DropoutPlant(KinematicPlant):
    """A kinematic plant whose sensor returns NaN (or inf) at chosen samples."""

    def __init__(self, *args, missing: set[int], value: float = np.nan, **kwargs) -> None:  # type: ignore[no-untyped-def]
        super().__init__(*args, **kwargs)
        self.missing, self.value, self.k = missing, value, 0

    def measure(self, rng):  # type: ignore[no-untyped-def]
        x = super().measure(rng)
        if self.k in self.missing:
            x = x.copy()
            x[self.k % 3] = self.value  # one bad component is enough to drop the sample
        return x

    def step(self, v):  # type: ignore[no-untyped-def]
        self.k += 1
        return super().step(v)


@functools.cache
def _clean_run(estimator: str):  # type: ignore[no-untyped-def]
    return _tracking_run(estimator, frozenset())[1]


def _tracking_run(estimator: str, missing: frozenset[int], value: float = np.nan, steps=800):  # type: ignore[no-untyped-def]
    """Track the paper's ellipse from its start for ``steps`` steps (σ = 0.5 mm, seed 0)."""
    traj = Ellipse([0.07, 0.03, 0.06], [0.02, 0.01], [1, 0, 0], [0, 1, 0], 5.0)
    ctrl = QPController(ROBOT, ControllerConfig(dt=DT))
    q0 = qpik.cold_start(ROBOT, np.full(5, 0.5), traj.position(0.0), mode="static").q_star
    plant = DropoutPlant(ROBOT, DT, lag=0.005, noise_std=5e-4, missing=missing, value=value)
    est = (
        FusionEstimator(ROBOT, DT, 0.005, 0.5) if estimator == "fusion" else MeasurementEstimator()
    )
    loop = ClosedLoop(ROBOT, plant, est, np.random.default_rng(0), q0)
    ref = TimeWarp(traj, 0.5)
    track(loop, ctrl, ref, steps, gain=50.0)
    end = ref.position(steps * DT)
    log = loop.build_log(
        method="qpik", x_home=end, x_start=end, handover_index=0, x_ref=end, x_target=end,
        phase=Phase.TRACKING,
    )  # fmt: skip
    return loop, log


@pytest.mark.parametrize("estimator", ["fusion", "measurement"])
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_missing_sensor_samples_are_bridged_and_the_limits_hold(
    estimator: str, value: float
) -> None:
    isolated = {100, 101, 400, 777}
    burst = set(range(600, 650))  # a 50 ms outage
    missing = frozenset(isolated | burst | {0})  # including the very first sample
    FAULTS_INJECTED["sensor_sample"] += len(missing)
    loop, log = _tracking_run(estimator, missing, value)
    clean = _clean_run(estimator)
    assert loop.missing_measurements == len(missing)
    bad = ~np.all(np.isfinite(log.x_meas), axis=1)
    assert set(np.flatnonzero(bad)) == missing  # logged honestly as not finite
    assert np.all(np.isfinite(log.x_est)) and np.all(np.isfinite(log.v_cmd))
    report = check_limits(log, ROBOT)
    assert report.counts["position_commanded"] == 0
    assert report.counts["velocity_commanded"] == 0
    assert report.counts["acceleration_commanded"] == 0
    # the estimate at the first sample (no measurement yet) is the model x(q0): exact at rest
    np.testing.assert_allclose(log.x_est[0], log.x_act[0], atol=1e-12)
    err = np.linalg.norm(log.x_target - log.x_act, axis=1)
    err_clean = np.linalg.norm(clean.x_target - clean.x_act, axis=1)
    if estimator == "fusion":
        # the model (exact for this plant) predicts through the outage: the true error stays
        # that of the clean run up to the bias filter's reaction, well under 0.1 mm extra
        assert np.max(np.abs(err[550:700] - err_clean[550:700])) < 1e-4
    else:
        # holding the last sample for 50 ms while the ellipse moves at ≤ 25 mm/s (≤ 1.3 mm):
        # the feedback acts on the stale sample, so the error grows to about twice that
        # (2.3 mm measured) plus the held sample's noise; 5 mm bounds it
        assert np.max(err[600:700]) < 5e-3


# ----------------------------------------------------------------- bounded worst-case time
def test_motion_cold_start_with_a_dead_solver_is_bounded_by_the_time_cap() -> None:
    opts = ColdStartConfig(time_cap=0.3)
    ctrl = QPController(ROBOT, ControllerConfig(dt=DT, scale_weight=opts.scale_weight))
    ctrl.solver = AlwaysFails("raise")
    plant = KinematicPlant(ROBOT, DT, lag=0.0, noise_std=0.0)
    loop = ClosedLoop(ROBOT, plant, MeasurementEstimator(), None, np.full(5, 0.5))
    x_start = np.array([0.07, 0.03, 0.06])
    res = motion_cold_start(loop, ctrl, x_start, opts, gain=50.0)
    assert res.status is ColdStartStatus.TIME_CAPPED
    assert res.iterations == 300  # exactly the cap: 0.3 s at 1 ms
    # s = 0 on every fallback step: the path clock waited (only the first step, whose
    # feed-forward is zero at the start of the minimum-jerk segment, advanced it by dt)
    assert res.info["path_progress"] <= DT / res.info["segment_duration"] + 1e-12
    log = loop.build_log(
        method="cold_start", x_home=ROBOT.position(np.full(5, 0.5)), x_start=x_start,
        handover_index=loop.k, x_ref=x_start, x_target=x_start, phase=Phase.TRACKING,
    )  # fmt: skip
    assert set(log.status) == {"fallback"}
    assert check_limits(log, ROBOT).counts["velocity_commanded"] == 0


def test_static_cold_start_undamped_from_a_singular_pose_returns_a_status() -> None:
    """``λ = 0`` at the stretched pose (``J Jᵀ`` singular) must not raise (min-norm solve)."""
    res = static_cold_start(ROBOT, np.zeros(5), [0.07, 0.03, 0.06], damping=0.0)
    assert res.status in (ColdStartStatus.CONVERGED, ColdStartStatus.ITERATION_CAPPED)
    assert np.all(np.isfinite(res.q_star)) and res.iterations <= 20


def test_zz_report_faults() -> None:
    """Print the faults injected by this file (``pytest -s``)."""
    print(f"\nfaults injected: {dict(FAULTS_INJECTED)} total={sum(FAULTS_INJECTED.values())}")
