"""MujocoPlant: the controllers against a MuJoCo-simulated arm (velocity and position servos)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import short_scenario

from qpik.cli import main
from qpik.errors import ConfigError, InvalidInputError
from qpik.robots import DHChain, JointLimits, paper_arm
from qpik.robots.mjcf import to_mjcf
from qpik.robots.mujoco import MujocoRobot
from qpik.sim.metrics import check_limits
from qpik.sim.plant import Plant
from qpik.sim.plants import MujocoPlant
from qpik.sim.plants.servo import design_gains, joint_inertia
from qpik.sim.recorded import simulate_recorded
from qpik.sim.scenario import load_scenario
from qpik.sim.simulate import simulate

DT = 1e-3  # [s]
T = 5e-3  # [s] servo time constant (the paper's lag)
H = DT / 4  # [s] physics step with the default 4 substeps
# The derived bounds on the measured motion (MujocoPlant.measured_bounds) are first order in
# the neglected terms (Coriolis offsets, inertia change within the servo memory, Γ sampled at 6
# configurations); their second-order remainder is ~ρ² ≈ 2.5e-5 for ρ ≈ 0.5 %. We allow 1 %.
BOUND_RTOL = 0.01  # [1]


def _one_joint() -> DHChain:
    """A 0.1 m rod turning about the vertical axis: no gravity torque, no coupling."""
    return DHChain([(0.0, 0.1, 0.0)], JointLimits.create(1, -3.0, 3.0, 1.0, 10.0))


def _planar_two_joint() -> DHChain:
    return DHChain([(0.0, 0.1, 0.0), (0.0, 0.1, 0.0)], JointLimits.create(2, -3.0, 3.0, 1.0, 10.0))


# ------------------------------------------------------------------------ protocol and model
def test_plant_protocol_rest_and_gravity_compensation() -> None:
    arm = paper_arm()
    plant = MujocoPlant(arm, DT, noise_std=0.0)
    assert isinstance(plant, Plant)
    q0 = np.full(5, 0.5)
    plant.reset(q0)
    np.testing.assert_array_equal(plant.q, q0)
    np.testing.assert_array_equal(plant.qvel, np.zeros(5))
    np.testing.assert_allclose(plant.ee_position(), arm.position(q0), rtol=0, atol=1e-12)
    for _ in range(300):  # 0.3 s of zero command: gravcomp cancels gravity exactly
        plant.step(np.zeros(5))
    np.testing.assert_allclose(plant.q, q0, rtol=0, atol=1e-12)
    # Without compensation the velocity servo sags at τ_g / k_v (~0.3 rad/s on joint 2).
    sagging = MujocoPlant(arm, DT, noise_std=0.0, gravity_compensation=False)
    sagging.reset(q0)
    for _ in range(300):
        sagging.step(np.zeros(5))
    assert np.max(np.abs(sagging.q - q0)) > 0.01  # [rad]
    np.testing.assert_allclose(sagging.ee_position(), arm.position(sagging.q), atol=1e-12)


def test_measure_is_seeded_and_needs_a_generator() -> None:
    plant = MujocoPlant(paper_arm(), DT, noise_std=5e-4)
    plant.reset(np.full(5, 0.5))
    a = plant.measure(np.random.default_rng(7))
    b = plant.measure(np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    assert 0.0 < np.linalg.norm(a - plant.ee_position()) < 10 * 5e-4 * np.sqrt(3)
    with pytest.raises(InvalidInputError, match=r"np\.random\.Generator"):
        plant.measure(None)


def test_velocity_servo_is_the_papers_lag_per_joint() -> None:
    # One joint: (M + h k_v) q̇⁺ = M q̇ + h k_v v per physics step (implicitfast), k_v = M/T,
    # so from rest q̇_k = v (1 − (1 + h/T)^(−4k)) exactly; h → 0 gives the lag e^(−t/T).
    plant = MujocoPlant(_one_joint(), DT, noise_std=0.0)
    np.testing.assert_allclose(plant.servo.time_constant, [T], rtol=1e-12)
    plant.reset([0.0])
    v = 0.5  # [rad/s]
    qvel = []
    for _ in range(50):
        plant.step([v])
        qvel.append(plant.qvel[0])
    k = np.arange(1, 51)
    np.testing.assert_allclose(qvel, v * (1 - (1 + H / T) ** (-4.0 * k)), rtol=0, atol=1e-12)
    # then the position lags the commanded ramp by T v (first-order lag)
    for _ in range(150):
        plant.step([v])
    assert plant.q_cmd[0] - plant.q[0] == pytest.approx(T * v, rel=1e-6)


def test_position_servo_follows_the_ramp_with_lag_T() -> None:
    plant = MujocoPlant(_one_joint(), DT, actuator="position", noise_std=0.0)
    kv, kp = design_gains(joint_inertia(plant.model, plant.chain.dof), "position", T)
    np.testing.assert_allclose(plant.servo.kv, kv, rtol=1e-12)
    np.testing.assert_allclose(plant.servo.kp, kp, rtol=1e-12)
    plant.reset([0.0])
    v = 0.5  # [rad/s]
    for _ in range(200):
        plant.step([v])
    assert plant.qvel[0] == pytest.approx(v, rel=1e-6)
    # k_v/k_p = T; the discrete servo (explicit spring, implicit damper) is within 3 %
    assert plant.q_cmd[0] - plant.q[0] == pytest.approx(T * v, rel=0.03)


@pytest.mark.parametrize("actuator", ["velocity", "position"])
def test_peak_gain_is_identity_without_coupling(actuator: str) -> None:
    # A non-negative kernel with unit DC gain: Γ = 1, the bounds transfer with no margin.
    # Tolerance: the 0.25 s horizon cuts a tail ~e^(−50); the discrete position servo
    # (explicit spring at ω h = 2h/T = 0.1) rings slightly, Γ − 1 ≈ 9e-5 (measured).
    plant = MujocoPlant(_one_joint(), DT, actuator=actuator, noise_std=0.0)
    np.testing.assert_allclose(plant.servo_peak_gain([0.3]), [[1.0]], rtol=0, atol=1e-3)
    coupled = MujocoPlant(_planar_two_joint(), DT, actuator=actuator, noise_std=0.0)
    gamma = coupled.servo_peak_gain([0.0, 0.5])
    assert gamma[0, 1] > 0.05 and gamma[1, 0] > 0.05  # the links push each other


def test_user_model_servos_are_kept_or_added(tmp_path: Path) -> None:
    robot = MujocoRobot.from_file("qpik:example_arm.xml", limits={"v_max": 1.0, "a_max": 10.0})
    plant = MujocoPlant(robot, DT)
    assert not plant.servo.added.any()  # the example's own <velocity> servos
    np.testing.assert_array_equal(plant.servo.kv, [50.0, 50.0, 20.0, 5.0, 5.0])
    with pytest.raises(InvalidInputError, match="is a velocity servo, but actuator='position'"):
        MujocoPlant(robot, DT, actuator="position")
    path = tmp_path / "bare.xml"  # a user file without actuators: qpik adds servos
    path.write_text(to_mjcf(paper_arm()))
    bare = MujocoPlant(path, DT, actuator="position")
    assert bare.servo.added.all() and bare.joint_names == tuple(f"joint{i}" for i in range(1, 6))
    with pytest.raises(InvalidInputError, match="brings its own"):
        MujocoPlant(robot, DT, joint_names=["elbow"])


# ------------------------------------------------------------------------ closed loop
def test_default_scenario_cold_start_converges_on_mujoco() -> None:
    sc = short_scenario(plant={"kind": "mujoco"})
    log, rec = simulate_recorded(sc)
    robot = sc.build_robot()
    assert log.info["cold_start_status"] == "converged"
    report = check_limits(log, robot)
    commanded = {k: c for k, c in report.counts.items() if k.endswith("_commanded")}
    assert commanded and not any(commanded.values()), commanded
    np.testing.assert_array_equal(rec.samples_q, log.q_act)
    vb, ab = rec.plant.measured_bounds(robot.limits, rec.samples_q, rec.samples_qvel)
    assert np.all(np.max(np.abs(rec.samples_qvel), axis=0) <= vb * (1 + BOUND_RTOL))
    assert np.all(np.max(np.abs(rec.qvel_differences()), axis=0) <= ab * (1 + BOUND_RTOL))
    assert np.linalg.norm(log.error_true[-1]) < 1e-3  # [m], tracking after the handover


@pytest.mark.parametrize("actuator", ["velocity", "position"])
def test_measured_motion_within_derived_margin_when_bounds_saturate(actuator: str) -> None:
    # A fast ellipse (period 0.7 s) and a cold start timed at the full limits: the joint box is
    # active for hundreds of steps, so the commands sit at v_max and a_max.
    sc = load_scenario().replace(
        plant={"kind": "mujoco", "actuator": actuator},
        trajectory={"period": 0.7},
        tracking={"duration": 0.6, "ramp_time": 0.1},
        cold_start={"speed_fraction": 1.0},
    )
    log, rec = simulate_recorded(sc)
    lim = sc.build_robot().limits
    assert np.count_nonzero(log.status == "bound_limited") > 100
    v_cmd = log.v_cmd
    a_cmd = np.diff(np.vstack([np.zeros((1, 5)), v_cmd]), axis=0) / log.dt
    assert np.all(np.abs(v_cmd) <= lim.v_max * (1 + 1e-9))
    assert np.all(np.abs(a_cmd) <= lim.a_max * (1 + 1e-6))
    assert np.max(np.abs(v_cmd) / lim.v_max) > 0.999  # the bounds are reached
    qvel, acc = rec.samples_qvel, rec.qvel_differences()
    vb, ab = rec.plant.measured_bounds(lim, rec.samples_q, qvel)
    assert np.all(np.max(np.abs(qvel), axis=0) <= vb * (1 + BOUND_RTOL))
    assert np.all(np.max(np.abs(acc), axis=0) <= ab * (1 + BOUND_RTOL))


def test_user_mjcf_example_closed_loop_converges() -> None:
    sc = load_scenario(_data("example_arm.toml")).replace(tracking={"duration": 0.3})
    log = simulate(sc)
    robot = sc.build_robot()
    assert isinstance(robot, MujocoRobot)
    assert log.info["cold_start_status"] == "converged"
    report = check_limits(log, robot)
    assert not any(c for k, c in report.counts.items() if k.endswith("_commanded"))
    assert np.linalg.norm(log.error_true[-1]) < 1e-3  # [m]


def _data(name: str) -> str:
    from importlib import resources

    return str(resources.files("qpik") / "data" / name)


# ------------------------------------------------------------------------ config and CLI
def test_plant_config_shorthand_and_errors() -> None:
    sc = load_scenario().replace(plant="mujoco")
    assert sc.plant.kind == "mujoco" and sc.plant.actuator == "velocity"
    assert load_scenario(_data("mujoco.toml")).plant.kind == "mujoco"
    with pytest.raises(ConfigError, match=r"plant\.lag=0\.0 s must be > 0"):
        simulate(sc.replace(plant={"lag": 0.0}))
    with pytest.raises(ConfigError, match="actuator"):
        sc.replace(plant={"actuator": "torque"})


SHORT_MUJOCO = """
plant = "mujoco"
[tracking]
duration = 0.1
[cold_start]
time_cap = 0.3
"""


def test_qpik_run_on_the_mujoco_plant(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    cfg = tmp_path / "mujoco.toml"
    cfg.write_text(SHORT_MUJOCO)
    assert main(["run", "--config", str(cfg), "--json", "--quiet"]) == 0
    (result,) = json.loads(capsys.readouterr().out)["results"]
    assert result["method"] == "qpik"
    assert result["info"]["cold_start_status"] == "time_capped"  # 0.3 s of the 1.7 s move
    assert result["over_limits"]["velocity_commanded"] == 0


def test_qpik_run_without_mujoco_prints_the_install_hint(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = tmp_path / "mujoco.toml"
    cfg.write_text(SHORT_MUJOCO)
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` now raises ImportError
    assert main(["run", "--config", str(cfg), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'qpik[mujoco]'" in err and len(err.strip().splitlines()) == 1
