"""Every baseline runs on the same (short) scenario and produces a log the metrics accept."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import short_scenario

from baselines import METHODS
from qpik.errors import ConfigError
from qpik.robots import paper_arm
from qpik.sim.log import Phase
from qpik.sim.metrics import check_limits, compute_metrics, kinematic_series
from qpik.sim.simulate import OWN_METHODS, simulate

ROBOT = paper_arm()
DT = 1e-3  # [s]
Q_HOME = np.full(5, 0.5)  # [rad]
ALL_METHODS = {**OWN_METHODS, **METHODS}


@pytest.fixture(scope="module")
def logs():  # type: ignore[no-untyped-def]
    """One run of every baseline on the default scenario with 0.3 s of tracking."""
    sc = short_scenario()
    return {name: simulate(sc, name, methods=ALL_METHODS) for name in METHODS}


@pytest.mark.parametrize("name", sorted(METHODS))
def test_baseline_log_is_accepted_by_the_metrics(logs, name: str) -> None:  # type: ignore[no-untyped-def]
    log = logs[name]
    assert log.method == name
    N = log.n_steps
    assert log.q_cmd.shape == (N + 1, 5) and log.v_cmd.shape == (N, 5)
    np.testing.assert_allclose(np.diff(log.q_cmd, axis=0), log.v_cmd * DT, atol=1e-12)
    assert np.all(np.isfinite(log.q_act)) and np.all(np.isfinite(log.x_act))
    m = compute_metrics(log, ROBOT, window_skip=0.1)  # the window must fit in 0.3 s
    json.dumps(m.to_dict())
    assert m.peak_speed_cmd > 0 and np.isfinite(m.tracking_rms_true)
    assert N - log.handover_index == 300  # the same 0.3 s of tracking for everyone


def transition(log):  # type: ignore[no-untyped-def]
    """Commanded series restricted to the transition steps (before the handover)."""
    series = kinematic_series(log)["commanded"]
    h = log.handover_index
    return {k: v[:h] for k, v in series.items()}


def test_lm_spike_is_the_whole_mismatch_in_one_step(logs) -> None:  # type: ignore[no-untyped-def]
    log = logs["lm"]
    assert log.handover_index == 0 and log.phase[0] == Phase.TRACKING
    spike = np.abs(log.v_cmd[0]).max()
    assert spike == pytest.approx(log.info["predicted_spike"])
    assert spike == pytest.approx(log.info["first_step_max_dq"] / DT)
    assert spike > 100.0  # hundreds of rad/s for ~0.6 rad in 1 ms
    assert np.abs(log.v_cmd[1:]).max() < 1.0  # afterwards it just tracks


def test_lm_spike_scales_with_dt_and_the_loop_spike_with_the_gain() -> None:
    fast = simulate(short_scenario(tracking={"duration": 0.02}), "lm", methods=ALL_METHODS)
    slow = simulate(
        short_scenario(tracking={"duration": 0.02}, controller={"dt": 2e-3}),
        "lm",
        methods=ALL_METHODS,
    )
    # the targets differ by 1 ms of trajectory (~0.03 mm): Δq agrees to ~1e-3 relative
    ratio = np.abs(fast.v_cmd[0]).max() / np.abs(slow.v_cmd[0]).max()
    assert ratio == pytest.approx(2.0, rel=1e-2)
    spikes = []
    for gain in (10.0, 20.0):
        sc = short_scenario(tracking={"duration": 0.02}, methods={"lm_loop": {"gain": gain}})
        log = simulate(sc, "lm_loop", methods=ALL_METHODS)
        spikes.append(np.abs(log.v_cmd[0]).max())
        assert spikes[-1] == pytest.approx(gain * log.info["first_step_max_dq"])
    assert spikes[1] / spikes[0] == pytest.approx(2.0, rel=1e-12)


def test_quintic_respects_the_bounds_but_wanders(logs) -> None:  # type: ignore[no-untyped-def]
    log = logs["quintic"]
    tr = transition(log)
    lim = ROBOT.limits
    assert np.all(np.abs(tr["velocity"]) <= lim.v_max * (1 + 1e-9))
    assert np.all(np.abs(tr["acceleration"]) <= lim.a_max * (1 + 1e-9))
    assert log.info["ik_status"] == "converged"
    assert compute_metrics(log, ROBOT).max_path_deviation > 1e-3  # "Cartesian wandering"


def test_ruckig_is_faster_than_the_quintic_and_within_limits(logs) -> None:  # type: ignore[no-untyped-def]
    log = logs["ruckig"]
    assert log.info["duration"] < logs["quintic"].info["duration"]
    np.testing.assert_allclose(log.info["q_star"], logs["quintic"].info["q_star"])
    tr = transition(log)
    lim = ROBOT.limits
    for key, bound in (("velocity", lim.v_max), ("acceleration", lim.a_max), ("jerk", lim.j_max)):
        assert np.all(np.abs(tr[key]) <= bound * (1 + 1e-6)), key


def test_mink_limits_velocity_but_not_acceleration(logs) -> None:  # type: ignore[no-untyped-def]
    log = logs["mink"]
    assert log.info["transition_status"] == "converged"
    tr = transition(log)
    assert np.all(np.abs(tr["velocity"]) <= ROBOT.limits.v_max * (1 + 1e-6))
    assert np.abs(tr["acceleration"]).max() > ROBOT.limits.a_max.max()  # mink: no accel limit


def test_paper_teleports_and_paper_motion_executes_the_iterations(logs) -> None:  # type: ignore[no-untyped-def]
    paper = logs["paper"]
    assert paper.handover_index == 1 and paper.status[0] == "teleport"
    assert any("teleport" in note for note in paper.notes)
    assert paper.info["cold_start_status"] == "converged"
    assert 1 <= paper.info["cold_start_iterations"] <= 20
    q_star = paper.q_cmd[1]
    assert np.linalg.norm(ROBOT.position(q_star) - paper.x_start) < 1e-4
    np.testing.assert_allclose(paper.v_cmd[0], (q_star - Q_HOME) / DT)
    motion = logs["paper_motion"]
    assert motion.handover_index == motion.info["cold_start_iterations"]
    np.testing.assert_allclose(motion.q_cmd[motion.handover_index], q_star, atol=1e-12)
    slow = simulate(
        short_scenario(
            tracking={"duration": 0.02}, methods={"paper_motion": {"iteration_period": 0.01}}
        ),
        "paper_motion",
        methods=ALL_METHODS,
    )
    # ten times longer per iteration: a ten times smaller spike
    ratio = np.abs(motion.v_cmd).max() / np.abs(slow.v_cmd[: slow.handover_index]).max()
    assert ratio == pytest.approx(10.0, rel=1e-9)
    # the paper's tracking starts at full trajectory speed: over the acceleration limit
    assert check_limits(paper, ROBOT).counts["acceleration_commanded"] > 0


@pytest.mark.parametrize(
    ("method", "options", "match"),
    [
        ("lm_loop", {"gain": -1.0}, r"methods\.lm_loop\.gain"),
        ("quintic", {"speed_fraction": 2.0}, r"methods\.quintic\.speed_fraction"),
        ("mink", {"colour": "red"}, "unknown key"),
    ],
)
def test_bad_baseline_options_are_config_errors(method: str, options: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        simulate(short_scenario(methods={method: options}), method, methods=ALL_METHODS)


def test_joint_space_targets_are_inside_the_position_limits() -> None:
    """quintic/ruckig move to the limit-aware IK solution: inside the position limits even for
    seeded Monte Carlo homes where the paper's unconstrained q* leaves ±π (experiments.
    monte_carlo, seed 7: homes 2, 4, 6), and still a solution of the start (< ε = 0.1 mm)."""
    from baselines.common import start_solution
    from qpik.cold_start import static_cold_start
    from qpik.sim.simulate import Setup

    homes = np.random.default_rng(7).uniform(-np.pi / 2, np.pi / 2, (8, 5))
    lim = ROBOT.limits
    outside_before = 0
    for i in (2, 4, 6):
        setup = Setup.from_scenario(short_scenario(cold_start={"q_home": homes[i].tolist()}))
        paper_q = static_cold_start(ROBOT, homes[i], setup.x_start).q_star
        outside_before += int(np.any(np.abs(paper_q) > np.pi))
        sol = start_solution(setup)
        assert sol.converged and np.all((sol.q_star >= lim.q_min) & (sol.q_star <= lim.q_max))
        assert np.linalg.norm(ROBOT.position(sol.q_star) - setup.x_start) < 1e-4
    assert outside_before == 3  # the unfair target these baselines used to move to


@pytest.mark.parametrize("name", ["quintic", "ruckig"])
def test_joint_space_baseline_from_a_hard_home_has_no_position_violation(name: str) -> None:
    homes = np.random.default_rng(7).uniform(-np.pi / 2, np.pi / 2, (8, 5))
    sc = short_scenario(cold_start={"q_home": homes[6].tolist()}, tracking={"duration": 0.05})
    log = simulate(sc, name, methods=ALL_METHODS)
    assert log.info["q_star_within_position_limits"]
    counts = check_limits(log, ROBOT).counts
    assert counts["position_commanded"] == counts["position_actual"] == 0
