"""The cold start on a plant with a first-order actuator lag (qpik.motion.actuator).

The plant here is the test's own: each joint integrates ``T_j ẇ + w = c`` (``c`` the command,
held over the period) with 50 explicit Euler substeps per period, not qpik's exact update; the
limits are checked by the test's own finite differences of the *actual* joint positions.
"""

from __future__ import annotations

import numpy as np
import pytest

import qpik
from qpik import ControllerConfig, InvalidInputError, QPController
from qpik.errors import ConfigError
from qpik.motion import ColdStart, MotionPhase
from qpik.motion.actuator import ActuatorLag, LagIdentifier
from qpik.sim.estimator import FusionEstimator
from qpik.sim.scenario import Scenario
from qpik.trajectory import segment_distance

DT = 1e-3  # [s]
Q0 = np.full(5, 0.5)
#: 40 % of the default move (x(q_0) to the ellipse's start, 51 mm): a short test
X_START = qpik.robots.paper_arm().position(Q0) + 0.4 * (
    np.array([0.070, 0.030, 0.060]) - qpik.robots.paper_arm().position(Q0)
)
#: unequal lags [s]: the joints would leave the line by their different delays
LAGS = np.array([5e-3, 4e-3, 3e-3, 2e-3, 1e-3])
SUBSTEPS = 50


class EulerLag:
    """``T_j ẇ + w = c``, ``q̇ = w`` per joint, explicit Euler at ``dt / SUBSTEPS``."""

    def __init__(self, q0: np.ndarray, lags: np.ndarray) -> None:
        self.q, self.w, self.lags = q0.copy(), np.zeros_like(q0), lags

    def step(self, c: np.ndarray) -> None:
        h = DT / SUBSTEPS
        for _ in range(SUBSTEPS):
            self.q = self.q + h * self.w
            self.w = self.w + h * (c - self.w) / self.lags


def controller() -> QPController:
    return QPController(qpik.robots.paper_arm(), ControllerConfig(dt=DT, scale_weight=0.01))


def closed_loop(motion: ColdStart, lags: np.ndarray, hold: int = 60):  # type: ignore[no-untyped-def]
    """The move on the lag plant, measured exactly (``x(q_a)``), and ``hold`` more cycles.

    Returns the actual joint positions (N+1, n), the commands (N, n) and the handover index.
    """
    robot = motion.robot
    plant = EulerLag(Q0, lags)
    q_cmd, v, a = Q0.copy(), np.zeros(5), np.zeros(5)
    qs, vs, handover = [plant.q.copy()], [], None
    for k in range(3000):
        out = motion.step(q_cmd, v, robot.position(plant.q), a_prev=a)
        if handover is None and out.phase is not MotionPhase.COLD_START:
            handover = k
        if handover is not None and k >= handover + hold:
            break
        a, v = (out.v - v) / DT, out.v
        q_cmd = q_cmd + v * DT
        plant.step(v)
        qs.append(plant.q.copy())
        vs.append(v.copy())
    assert handover is not None
    return np.array(qs), np.array(vs), handover


def line_deviation(robot: qpik.robots.DHChain, q_a: np.ndarray, handover: int) -> float:
    """Largest distance [m] of ``x(q_a)`` from the segment up to the arrival: the first sample
    at or after the handover within 0.1 mm of the target (the last one if none is)."""
    x = np.array([robot.position(q) for q in q_a])
    err = np.linalg.norm(x - X_START, axis=1)
    near = np.flatnonzero(err[handover:] < 1e-4)
    arrived = handover + int(near[0]) if near.size else x.shape[0] - 1
    return float(segment_distance(x[: arrived + 1], x[0], X_START).max())


#: the line tolerance of the compensated move: every joint lags like the slowest (T_r = 5 ms),
#: so the actual joint position is a convex average of points of the joint path over a window
#: of spread ~T_r |q̇|, off the line by at most ½ |∂²x/∂q²| T_r² n v_max², with
#: |∂²x/∂q²| <= the arm's reach 0.135 m: 8.4e-6 m
LINE_TOLERANCE = 0.5 * 0.135 * LAGS.max() ** 2 * 5 * 1.0**2


def over(values: np.ndarray, limit: np.ndarray) -> int:
    return int(np.sum(np.abs(values) > limit * (1.0 + 1e-9)))


def test_the_lagged_arm_stays_on_the_line_within_its_actual_limits() -> None:
    robot = qpik.robots.paper_arm()
    lim = robot.limits
    motion = ColdStart(controller(), X_START, q=Q0, actuator_lag=LAGS)
    q_a, v_cmd, handover = closed_loop(motion, LAGS)
    assert motion.status.value == "converged"
    # the test's own limit check on the actual motion: forward differences at dt from rest
    v_a = np.diff(q_a, axis=0) / DT
    a_a = np.diff(np.vstack([np.zeros((1, 5)), v_a]), axis=0) / DT
    assert over(v_a, lim.v_max) == 0 and over(a_a, lim.a_max) == 0
    # the command box is still the hard constraint
    a_c = np.diff(np.vstack([np.zeros((1, 5)), v_cmd]), axis=0) / DT
    assert over(v_cmd, lim.v_max) == 0 and over(a_c, lim.a_max) == 0
    assert np.all(lim.v_max == 1.0)  # the tolerance's v_max
    assert line_deviation(robot, q_a, handover) < LINE_TOLERANCE


def test_without_the_model_the_same_plant_leaves_the_line() -> None:
    """The same loop with the command taken for the motion: the bound above does not hold
    (the joints' different delays put the end effector off the line), the reason for the
    model."""
    robot = qpik.robots.paper_arm()
    q_a, _, handover = closed_loop(ColdStart(controller(), X_START, q=Q0), LAGS)
    assert line_deviation(robot, q_a, handover) > 3 * LINE_TOLERANCE


def test_zero_lags_are_the_ideal_plant() -> None:
    """``T = 0`` on every joint: no margin, no compensation, the reference itself."""
    plain = ColdStart(controller(), X_START, q=Q0)
    zero = ColdStart(controller(), X_START, q=Q0, actuator_lag=0.0)
    assert zero.plan_limits is zero.limits
    for motion in (plain, zero):
        q, v = Q0.copy(), np.zeros(5)
        vs = []
        for _ in range(300):
            out = motion.step(q, v)
            v = out.v
            q = q + v * DT
            vs.append(v)
        motion.commands = np.array(vs)  # type: ignore[attr-defined]
    np.testing.assert_allclose(zero.commands, plain.commands, rtol=0, atol=1e-9)  # type: ignore[attr-defined]


def test_margins_leave_room_for_the_compensation() -> None:
    """A ramp through the lag's inverse: ``c − v`` settles at ``(D_j − D_r) a`` (module doc),
    within the reduced limits' share."""
    lag = ActuatorLag(LAGS, 5, DT, reference_lag=0.0)
    a = 2.0  # [rad/s²]
    for k in range(200):
        v = np.full(5, a * k * DT)
        c = lag.command(v)
        lag.observe(c)
    D = DT / (1.0 - np.exp(-DT / LAGS))
    np.testing.assert_allclose(c - v, (D - DT) * a, rtol=1e-6)
    reduced = lag.limits(qpik.robots.paper_arm().limits)
    lim = qpik.robots.paper_arm().limits
    assert lim.j_max is not None and reduced.j_max is not None
    # v' + Δ a' <= v_max, a' + Δ j' <= a_max, j' (1 + 2Δ/dt) <= j_max
    assert np.all(reduced.v_max + lag.margin * reduced.a_max <= lim.v_max * (1 + 1e-12))
    assert np.all(reduced.a_max + lag.margin * reduced.j_max <= lim.a_max * (1 + 1e-12))
    assert np.all(reduced.j_max * (1 + 2 * lag.margin / DT) <= lim.j_max * (1 + 1e-12))


def test_identified_lags_converge_to_the_true_ones() -> None:
    """RLS on the test plant's response to a smooth command: the central difference's bias is
    ``(ω dt)²/6`` ≈ 2e-4 relative at 5 Hz, the Euler substeps' ``O(h/T)`` ≈ 2e-3 at 1 ms."""
    rng = np.random.default_rng(3)
    lags = np.array([5e-3, 2e-3, 8e-3])
    plant = EulerLag(np.zeros(3), lags)
    ident = LagIdentifier(3, DT)
    freq = rng.uniform(1.0, 5.0, (3, 3))
    phase = rng.uniform(0.0, 2 * np.pi, (3, 3))
    q_cmd = np.zeros(3)
    for k in range(1000):
        ident.update(q_cmd, plant.q)
        t = k * DT
        c = np.sum(np.sin(2 * np.pi * freq * t + phase), axis=1) * 0.3
        plant.step(c)
        q_cmd = q_cmd + c * DT
    np.testing.assert_allclose(ident.time_constants, lags, rtol=1e-2)
    assert ident.samples == 998


@pytest.mark.parametrize(
    "bad",
    [-1e-3, np.nan, np.inf, [5e-3, 5e-3], [5e-3] * 4 + [-1e-3], True, "fast", np.eye(5) * -1e-3],
)
def test_a_bad_lag_is_refused_before_anything_runs(bad: object) -> None:
    ctrl = controller()
    with pytest.raises(InvalidInputError, match="actuator_lag"):
        ColdStart(ctrl, X_START, q=Q0, actuator_lag=bad)


def test_a_reference_lag_needs_a_lag() -> None:
    with pytest.raises(InvalidInputError, match="reference_lag"):
        ColdStart(controller(), X_START, reference_lag=1e-3)


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"actuator_lag": -0.005}, r"actuator_lag=-0\.005"),
        ({"actuator_lag": [0.005, 0.005]}, "must have 5 entries"),
        ({"actuator_lag": [0.005, 0.005, float("nan"), 0.005, 0.005]}, r"actuator_lag\[2\]"),
        ({"actuator_lag": "servo"}, "actuator_lag"),
        ({"reference_lag": 0.001}, "needs cold_start.actuator_lag"),
    ],
)
def test_a_bad_scenario_lag_is_a_config_error(table: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        Scenario.from_dict({"cold_start": table})


def test_the_coupled_estimator_update_is_the_scalar_one_on_a_diagonal() -> None:
    """The coupled ramp update ``e ← A e + (I − A) T v`` with ``T = T_d I`` is the plant's
    scalar ``α, β`` update (two derivations of one exact discretisation)."""
    robot = qpik.robots.paper_arm()
    scalar = FusionEstimator(robot, DT, 5e-3)
    vector = FusionEstimator(robot, DT, np.full(5, 5e-3))
    coupled = FusionEstimator(robot, DT, np.eye(5) * 5e-3)
    rng = np.random.default_rng(0)
    for est in (scalar, vector, coupled):
        est.reset(Q0)
    for _ in range(50):
        v = rng.uniform(-1.0, 1.0, 5)
        for est in (scalar, vector, coupled):
            est.predict(v)
    np.testing.assert_allclose(vector.prediction(), scalar.prediction(), rtol=0, atol=1e-14)
    np.testing.assert_allclose(coupled.prediction(), scalar.prediction(), rtol=0, atol=1e-14)


def test_the_mujoco_lag_matrix_diagonal_is_the_servo_time_constants() -> None:
    pytest.importorskip("mujoco")
    from qpik.sim.plants import MujocoPlant

    plant = MujocoPlant(qpik.robots.paper_arm(), DT)
    T = plant.lag_matrix(plant.model.qpos0[plant.chain.qpos])
    np.testing.assert_allclose(np.diag(T), plant.time_constants, rtol=1e-9)
    np.testing.assert_allclose(T, T.T, atol=1e-12)  # M/k_v with one gain on every joint


def test_plant_resolves_to_the_plants_own_lag() -> None:
    from qpik.sim.plant import KinematicPlant
    from qpik.sim.simulate import plant_lag

    robot = qpik.robots.paper_arm()
    np.testing.assert_array_equal(
        plant_lag("plant", KinematicPlant(robot, DT, lag=4e-3), Q0), np.full(5, 4e-3)
    )
    assert plant_lag(None, KinematicPlant(robot, DT), Q0) is None
    with pytest.raises(ConfigError, match="states no lag"):
        plant_lag("plant", object(), Q0)


def test_a_pose_move_refuses_the_actuator_model() -> None:
    robot = qpik.robots.example_arm7()
    ctrl = QPController(robot, ControllerConfig(dt=DT))
    q = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])
    with pytest.raises(InvalidInputError, match="position moves only"):
        ColdStart(ctrl, robot.pose(q), actuator_lag=5e-3)
