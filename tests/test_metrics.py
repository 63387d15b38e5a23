"""Metrics and check_limits on hand-built logs (known answers) and on the default run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from qpik.robots import paper_arm
from qpik.sim.log import Phase, SimLog
from qpik.sim.metrics import (
    check_limits,
    compute_metrics,
    differences,
    format_table,
    path_deviation,
    sync_index,
)

DT = 1e-3  # [s]
ROBOT = paper_arm()  # |q| <= π, |q̇| <= 1, |q̈| <= 10, |q⃛| <= 1000


def make_log(v: np.ndarray, *, q_act: np.ndarray | None = None, handover: int = 0) -> SimLog:
    """A log whose commanded positions integrate ``v`` (N, n) from zero; EE = x(q_cmd)."""
    n_steps, n = v.shape
    q_cmd = np.vstack([np.zeros(n), np.cumsum(v, axis=0) * DT])
    q_act = q_cmd if q_act is None else q_act
    x = np.array([ROBOT.position(q) for q in q_act])
    phase = np.where(np.arange(n_steps + 1) < handover, Phase.COLD_START, Phase.TRACKING)
    return SimLog(
        method="synthetic",
        dt=DT,
        t=np.arange(n_steps + 1) * DT,
        q_cmd=q_cmd,
        q_act=q_act,
        v_cmd=v,
        x_act=x,
        x_meas=x,
        x_est=x,
        x_ref=x,
        x_target=x.copy(),
        w=np.array([ROBOT.manipulability(q) for q in q_act]),
        phase=phase.astype(np.int8),
        status=np.array(["ok"] * n_steps),
        scale=np.ones(n_steps),
        compute_time=np.full(n_steps, 1e-4),
        x_home=x[0],
        x_start=x[handover],
        handover_index=handover,
    )


def ramp_to_limit(steps: int = 200) -> np.ndarray:
    """Joint 0 accelerates at exactly a_max to exactly v_max, then cruises; others at rest."""
    v = np.zeros((steps, 5))
    v[:, 0] = np.minimum(10.0 * DT * np.arange(1, steps + 1), 1.0)
    return v


def test_exactly_at_the_limits_is_not_over() -> None:
    """v = v_max and a = a_max exactly (up to rounding of the differences) count as inside."""
    report = check_limits(make_log(ramp_to_limit()), ROBOT)
    for source in ("commanded", "actual"):
        for quantity in ("position", "velocity", "acceleration"):
            assert report.counts[f"{quantity}_{source}"] == 0
        # the jerk of the ramp's start and end (±1e4 rad/s³) is over j_max = 1000 rad/s³
        assert report.counts[f"jerk_{source}"] == 2
    assert not report.ok and report.total == 4
    assert report.peaks["velocity_commanded"] == pytest.approx(1.0)
    assert report.peaks["acceleration_commanded"] == pytest.approx(10.0)
    # the jerk of a ramp start: 10 rad/s² from rest in one step = 1e4 rad/s³ > 1000
    assert report.peaks["jerk_commanded"] == pytest.approx(1e4)


def test_every_sample_over_a_limit_is_reported() -> None:
    v = np.zeros((50, 5))
    v[10:, 2] = 0.005  # one step of 5 rad/s² (ok) ...
    v[20, 2] = 1.5  # ... a spike over v_max; its acceleration is 1495 rad/s² then -1495
    report = check_limits(make_log(v), ROBOT)
    vel = [x for x in report.violations if x.quantity == "velocity" and x.source == "commanded"]
    assert [(x.index, x.joint, x.value, x.limit) for x in vel] == [(20, 2, 1.5, 1.0)]
    assert vel[0].t == pytest.approx(0.020)
    acc = [x for x in report.violations if x.quantity == "acceleration" and x.source == "commanded"]
    assert sorted(x.index for x in acc) == [20, 21]
    assert report.counts["velocity_commanded"] == 1
    assert report.counts["acceleration_commanded"] == 2
    assert report.counts["position_commanded"] == 0


def test_commanded_and_actual_are_separate() -> None:
    v = np.zeros((30, 5))
    q_act = np.vstack([np.zeros(5), np.cumsum(v, axis=0) * DT])
    q_act[15, 1] = 3.5  # an actual sample beyond q_max = π, commanded fine
    report = check_limits(make_log(v, q_act=q_act), ROBOT)
    pos = [x for x in report.violations if x.quantity == "position"]
    assert len(pos) == 1 and pos[0].source == "actual" and pos[0].index == 15
    assert pos[0].limit == pytest.approx(np.pi)
    assert report.counts["position_commanded"] == 0


def test_differences_assume_rest_before_t0() -> None:
    v = np.array([[0.01], [0.03], [0.03]])
    a, j = differences(v, DT)
    np.testing.assert_allclose(a[:, 0], [10.0, 20.0, 0.0])
    np.testing.assert_allclose(j[:, 0], [1e4, 1e4, -2e4])


def test_sync_time_and_path_deviation() -> None:
    log = make_log(ramp_to_limit(100), handover=60)
    err = np.zeros((101, 3))
    err[:40, 0] = 1e-3  # error 1 mm until sample 39, then zero
    log = SimLog(**{**log.__dict__, "x_target": log.x_act + err})
    assert sync_index(log) == 40
    m = compute_metrics(log, ROBOT, window_skip=0.0)
    assert m.sync_time == pytest.approx(0.040)
    # the path x(q) is curved (joint 0 turns about z): compare with a direct distance
    dev = path_deviation(log)
    assert dev.shape == (61,)  # samples 0..handover
    assert m.max_path_deviation == pytest.approx(dev.max())
    never = SimLog(**{**log.__dict__, "x_target": log.x_act + 1e-3})
    assert sync_index(never) is None and compute_metrics(never, ROBOT).sync_time is None


def test_metrics_of_the_default_run_are_json_ready(default_log) -> None:  # type: ignore[no-untyped-def]
    m = compute_metrics(default_log, ROBOT)
    d = m.to_dict()
    json.dumps(d)  # serialisable
    assert d["method"] == "qpik"
    assert m.tracking_window[0] == pytest.approx(default_log.handover_time + 0.5)
    # measured error includes the 0.5 mm/axis sensor noise: RMS ≈ sqrt(3)·0.5 mm ≫ true error
    assert 0.7e-3 < m.tracking_rms_meas < 1.0e-3
    assert m.tracking_rms_true < 0.1e-3
    assert m.step_time_median > 0 and m.step_time_p99 >= m.step_time_median
    assert m.w_mean_cold_start > 0 and m.w_min_tracking > 0
    table = format_table([m, m])
    assert "qpik" in table and "max path deviation [mm]" in table
