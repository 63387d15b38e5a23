"""Kinematic plant (exact lag discretisation, noise) and the feedback estimators."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from qpik.errors import InvalidInputError
from qpik.robots import paper_arm
from qpik.sim.estimator import FusionEstimator, MeasurementEstimator, make_estimator
from qpik.sim.metrics import differences
from qpik.sim.plant import KinematicPlant, Plant, lag_coefficients

Q0 = np.full(5, 0.5)  # [rad]


def exact_step(q_a: float, q_c: float, v: float, dt: float, lag: float) -> float:
    """Reference: the continuous system ``T q̇_a = q_c − q_a``, ``q̇_c = v``, ``v̇ = 0`` over dt."""
    A = np.array([[-1 / lag, 1 / lag, 0], [0, 0, 1], [0, 0, 0]])
    return float((expm(A * dt) @ [q_a, q_c, v])[0])


@pytest.mark.parametrize(("dt", "lag"), [(1e-3, 5e-3), (1e-3, 1e-4), (1e-2, 5e-3), (2e-3, 1.0)])
def test_lag_update_is_exact(dt: float, lag: float) -> None:
    rng = np.random.default_rng(1)
    alpha, beta = lag_coefficients(dt, lag)
    for _ in range(20):
        qa, qc, v = rng.normal(size=3)
        ours = alpha * qa + (1 - alpha) * qc + beta * v
        # expm is accurate to ~1e-15 relative here
        assert ours == pytest.approx(exact_step(qa, qc, v, dt, lag), abs=1e-13)


def test_lag_is_a_convex_average() -> None:
    """b0 = β/dt and b1 = 1 − α − b0 are >= 0 for every dt/T_d: the property the metrics use."""
    for ratio in np.logspace(-4, 3, 200):
        alpha, beta = lag_coefficients(ratio, 1.0)
        b0 = beta / ratio
        assert b0 >= 0.0 and 1 - alpha - b0 >= -1e-15 and 0 <= alpha < 1


def test_plant_follows_commands_and_bounds_actual_differences() -> None:
    robot = paper_arm()
    plant = KinematicPlant(robot, dt=1e-3, lag=5e-3, noise_std=0.0)
    assert isinstance(plant, Plant)
    plant.reset(Q0)
    rng = np.random.default_rng(2)
    # a random command with bounded steps (acceleration <= 10 rad/s²)
    v = np.cumsum(rng.uniform(-0.01, 0.01, size=(3000, 5)), axis=0)
    q_act = [plant.q]
    for vk in v:
        q_act.append(plant.step(vk))
    np.testing.assert_allclose(plant.q_cmd, Q0 + v.sum(axis=0) * 1e-3, atol=1e-12)
    va = np.diff(np.array(q_act), axis=0) / 1e-3
    a_cmd, j_cmd = differences(v, 1e-3)
    a_act, j_act = differences(va, 1e-3)
    # convex average: no actual finite difference exceeds the commanded maximum (+ rounding)
    assert np.abs(va).max() <= np.abs(v).max() + 1e-9
    assert np.abs(a_act).max() <= np.abs(a_cmd).max() + 1e-6
    assert np.abs(j_act).max() <= np.abs(j_cmd).max() + 1e-3
    np.testing.assert_allclose(plant.ee_position(), robot.position(plant.q))


def test_zero_lag_is_the_command() -> None:
    plant = KinematicPlant(paper_arm(), dt=1e-3, lag=0.0, noise_std=0.0)
    plant.reset(Q0)
    plant.step(np.full(5, 0.3))
    np.testing.assert_allclose(plant.q, Q0 + 0.3e-3, atol=1e-15)


def test_noise_is_seeded_and_has_the_stated_std() -> None:
    robot = paper_arm()
    plant = KinematicPlant(robot, noise_std=5e-4)
    plant.reset(Q0)
    x = robot.position(Q0)
    draws = np.array([plant.measure(np.random.default_rng(7)) for _ in range(2)])
    np.testing.assert_array_equal(draws[0], draws[1])  # same seed, same draw
    rng = np.random.default_rng(3)
    err = np.array([plant.measure(rng) for _ in range(4000)]) - x
    # 12000 samples: the std estimate has relative standard error 1/sqrt(2·12000) ≈ 0.65 %
    assert err.std() == pytest.approx(5e-4, rel=0.03)
    assert np.abs(err.mean(axis=0)).max() < 4 * 5e-4 / np.sqrt(4000)
    with pytest.raises(InvalidInputError, match="Generator"):
        plant.measure(None)
    quiet = KinematicPlant(robot, noise_std=0.0)
    quiet.reset(Q0)
    np.testing.assert_array_equal(quiet.measure(None), x)


def test_plant_rejects_bad_input() -> None:
    robot = paper_arm()
    with pytest.raises(InvalidInputError, match="lag"):
        KinematicPlant(robot, lag=-1.0)
    with pytest.raises(InvalidInputError, match="dt"):
        KinematicPlant(robot, dt=0.0)
    plant = KinematicPlant(robot)
    with pytest.raises(InvalidInputError, match="q0"):
        plant.reset(np.full(5, np.nan))
    plant.reset(Q0)
    with pytest.raises(InvalidInputError, match="v"):
        plant.step(np.zeros(4))


def run_estimator(est, plant, rng, steps, v, offset=None):  # type: ignore[no-untyped-def]
    offset = np.zeros(3) if offset is None else offset
    est.reset(Q0)
    plant.reset(Q0)
    out = []
    for _ in range(steps):
        x_hat = est.correct(plant.measure(rng) + offset)
        out.append((x_hat, plant.ee_position()))
        plant.step(v)
        est.predict(v)
    return np.array(out)


def test_fusion_estimator_exact_model_and_noise_reduction() -> None:
    robot = paper_arm()
    v = np.array([0.2, -0.1, 0.05, 0.1, -0.2])  # [rad/s]
    exact = run_estimator(
        FusionEstimator(robot, 1e-3, 5e-3, 0.5), KinematicPlant(robot, noise_std=0.0), None, 300, v
    )
    np.testing.assert_allclose(exact[:, 0], exact[:, 1], atol=1e-15)  # model = plant
    rng = np.random.default_rng(4)
    noisy = run_estimator(
        FusionEstimator(robot, 1e-3, 5e-3, 0.05),
        KinematicPlant(robot, noise_std=5e-4),
        rng,
        2000,
        v,
    )
    err = noisy[500:, 0] - noisy[500:, 1]
    L = 1 - np.exp(-1e-3 / 0.05)
    one_stage = 5e-4 * np.sqrt(L / (2 - L))  # per-axis std of a one-stage filter [m]
    assert err.std() < one_stage  # the second stage only reduces it
    assert err.std() < 0.1 * 5e-4


def test_fusion_estimator_removes_a_constant_model_error() -> None:
    robot = paper_arm()
    offset = np.array([1e-3, -2e-3, 0.5e-3])  # [m], e.g. a calibration error of the sensor
    tau = 0.02  # [s]
    out = run_estimator(
        FusionEstimator(robot, 1e-3, 5e-3, tau),
        KinematicPlant(robot, noise_std=0.0),
        None,
        400,
        np.zeros(5),
        offset,
    )
    # critically damped 2nd order: residual (1 + t/τ) e^{-t/τ} at t = 0.4 s = 20 τ is ~4e-8
    np.testing.assert_allclose(out[-1, 0] - out[-1, 1], offset, atol=1e-9)


def test_measurement_estimator_and_factory() -> None:
    est = MeasurementEstimator()
    x = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(est.correct(x), x)
    assert isinstance(make_estimator("fusion", paper_arm(), 1e-3, 5e-3), FusionEstimator)
    with pytest.raises(InvalidInputError, match="estimator"):
        make_estimator("kalman", paper_arm(), 1e-3, 5e-3)
