"""simulate(): log consistency, determinism, validation (bad input never crashes mid-run)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import short_scenario

from qpik.commands.methods import available_methods
from qpik.controller import StepStatus
from qpik.errors import ConfigError
from qpik.sim.log import Phase
from qpik.sim.scenario import Scenario, load_scenario
from qpik.sim.simulate import simulate

BASELINES = ["lm", "lm_loop", "mink", "paper", "paper_motion", "quintic", "ruckig"]


def test_log_is_consistent(default_log) -> None:  # type: ignore[no-untyped-def]
    log = default_log
    N = log.n_steps
    assert log.t.shape == (N + 1,) and log.q_cmd.shape == (N + 1, 5) and log.v_cmd.shape == (N, 5)
    for arr in (log.x_act, log.x_meas, log.x_est, log.x_ref, log.x_target):
        assert arr.shape == (N + 1, 3) and np.all(np.isfinite(arr))
    np.testing.assert_allclose(np.diff(log.t), log.dt, rtol=1e-9)
    # the commanded position integrates the commands exactly (zero-order hold of v)
    np.testing.assert_allclose(np.diff(log.q_cmd, axis=0), log.v_cmd * log.dt, atol=1e-15)
    assert log.q_cmd[0] == pytest.approx(np.full(5, 0.5))
    np.testing.assert_allclose(log.x_home, [0.04398465, 0.02402892, 0.10368292], atol=1e-8)
    np.testing.assert_allclose(log.x_start, [0.070, 0.030, 0.060])
    # phases: cold start, then tracking from the handover on
    h = log.handover_index
    assert np.all(log.phase[:h] == Phase.COLD_START) and np.all(log.phase[h:] == Phase.TRACKING)
    np.testing.assert_allclose(log.x_target[:h], np.tile(log.x_start, (h, 1)))
    assert set(log.status) <= {s.value for s in StepStatus}
    assert np.all(log.compute_time > 0)
    assert log.n_steps == h + 3000  # tracking.duration = 3 s at dt = 1 ms


def test_true_and_measured_errors_are_logged_separately(default_log) -> None:  # type: ignore[no-untyped-def]
    noise = default_log.x_meas - default_log.x_act
    # σ = 0.5 mm per axis; ~14000 samples → the std estimate is within ~1 %
    assert noise.std() == pytest.approx(5e-4, rel=0.05)
    np.testing.assert_allclose(
        default_log.error_measured - default_log.error_true, -noise, atol=1e-15
    )


def test_same_seed_same_run_other_seed_other_noise() -> None:
    a = simulate(short_scenario(cold_start={"time_cap": 0.05}, tracking={"duration": 0.05}))
    b = simulate(short_scenario(cold_start={"time_cap": 0.05}, tracking={"duration": 0.05}))
    c = simulate(short_scenario(cold_start={"time_cap": 0.05}, tracking={"duration": 0.05}, seed=1))
    np.testing.assert_array_equal(a.x_meas, b.x_meas)
    np.testing.assert_array_equal(a.v_cmd, b.v_cmd)
    assert not np.allclose(a.x_meas, c.x_meas)


def test_static_mode_of_qpik_teleports_honestly() -> None:
    log = simulate(short_scenario(cold_start={"mode": "static"}))
    assert log.method == "qpik_static" and log.handover_index == 1
    assert log.status[0] == "teleport" and any("teleport" in n for n in log.notes)
    assert np.abs(log.v_cmd[0]).max() > 100.0  # Δq/dt with Δq ~ 0.6 rad


def test_methods_are_registered() -> None:
    assert available_methods() == sorted(["qpik", *BASELINES])
    with pytest.raises(ConfigError, match="choose one of"):
        simulate(load_scenario(), method="nope")


@pytest.mark.parametrize(
    ("tables", "match"),
    [
        ({"trajectory": {"period": 0.0}}, r"trajectory\.period"),
        ({"trajectory": {"period": -2.0}}, r"trajectory\.period"),
        ({"trajectory": {"start": [0.2, 0.0, 0.05]}}, "unreachable"),
        # start inside the reach, but the far end of the ellipse (x = 160 mm) is not
        ({"trajectory": {"start": [0.12, 0.0, 0.0], "phase": np.pi}}, "t=2.5 s.*unreachable"),
        ({"cold_start": {"q_home": [float("nan"), 0.5, 0.5, 0.5, 0.5]}}, r"q_home"),
        ({"cold_start": {"q_home": [0.5, 0.5, 0.5, 0.5]}}, r"q_home must have 5"),
        ({"cold_start": {"q_home": [4.0, 0.5, 0.5, 0.5, 0.5]}}, r"outside the joint range"),
        ({"plant": {"lag": -1.0}}, r"plant\.lag"),
        ({"controller": {"dt": 0.0}}, r"controller\.dt"),
        ({"robot": {"name": "r2d2"}}, r"robot\.name"),
        ({"trajectory": {"plane": "xy"}}, "unknown key"),
    ],
)
def test_bad_scenarios_fail_before_running(tables: dict, match: str) -> None:
    data = load_scenario().model_dump()
    for key, value in tables.items():
        data[key] = {**data[key], **value}
    with pytest.raises(ConfigError, match=match):
        Scenario.from_dict(data)


def test_nan_in_toml_is_a_config_error(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("[cold_start]\nq_home = [nan, 0.5, 0.5, 0.5, 0.5]\n")
    with pytest.raises(ConfigError, match="q_home"):
        load_scenario(p)


def test_segment_trajectory_kind() -> None:
    sc = short_scenario(
        trajectory={"kind": "segment", "end": [0.07, 0.05, 0.06], "segment_duration": 0.2}
    )
    log = simulate(sc)
    assert log.info["cold_start_status"] == "converged"
    with pytest.raises(ConfigError, match=r"trajectory\.end"):
        short_scenario(trajectory={"kind": "segment"})


def test_the_simulated_qpik_method_is_the_online_cold_start_a_user_calls() -> None:
    """``simulate`` drives :class:`qpik.motion.ColdStart` itself: on an ideal plant (no lag, no
    noise, the measurement as the estimate) its commands equal those of a hand-written loop
    calling the same object, through the move, the handover and the tracking."""
    import qpik
    from qpik.motion import ColdStart
    from qpik.sim.simulate import Setup
    from qpik.trajectory import TimeWarp

    sc = short_scenario(
        plant={"lag": 0.0, "noise_std": 0.0, "estimator": "measurement"},
        tracking={"duration": 0.1},
    )
    log = simulate(sc)
    setup = Setup.from_scenario(sc)
    cfg = setup.controller.model_copy(update={"scale_weight": sc.cold_start.scale_weight})
    motion = ColdStart.from_config(
        qpik.QPController(setup.robot, cfg),
        setup.x_start,
        sc.cold_start,
        trajectory=setup.trajectory,
        gain=setup.gain,
        ramp_time=sc.tracking.ramp_time,
        q=setup.q_home,  # the simulator plans before its loop, from the home at rest
    )
    q, v, a = setup.q_home.copy(), np.zeros(5), np.zeros(5)
    for k in range(log.n_steps):
        out = motion.step(q, v, a_prev=a)
        np.testing.assert_allclose(out.v, log.v_cmd[k], rtol=0, atol=1e-12)
        a, v = (out.v - v) / setup.dt, out.v
        q = q + v * setup.dt
    assert log.handover_index < log.n_steps
    warp = TimeWarp(setup.trajectory, sc.tracking.ramp_time)
    np.testing.assert_allclose(log.x_ref[-1], warp.position(0.1), atol=1e-12)
