"""The actuator model beyond the move: the reported step, tracking, an identified lag.

The plant is the test's own: ``T ẇ + w = c``, ``q̇ = w`` with a coupled (5, 5) lag ``T``
(symmetric, eigenvalues 0.64–6.0 ms; a diagonal ``T`` is the per-joint lag), explicit Euler at
``dt / 50``, not qpik's exact update. On a per-joint lag the actual motion of a command inside
the box is a convex average of commanded positions and stays inside the limits; the coupling
mixes the joints (as a mass matrix does a velocity servo's), so a command at a joint's limit
drives the actual motion past it. The limits are checked by the test's own finite differences
of the actual joint positions.
"""

from __future__ import annotations

import numpy as np
import pytest

import qpik
from qpik import ControllerConfig, InvalidInputError, QPController
from qpik.controller import StepStatus
from qpik.motion import ColdStart, CommandKind, MotionPhase, MotionStatus, MotionStep
from qpik.motion.identify_phase import IDENTIFY_CYCLES
from qpik.trajectory import Ellipse, segment_distance

DT = 1e-3  # [s]
Q0 = np.full(5, 0.5)
X_START = qpik.robots.paper_arm().position(Q0) + 0.4 * (
    np.array([0.070, 0.030, 0.060]) - qpik.robots.paper_arm().position(Q0)
)
LAGS = np.array([5e-3, 4e-3, 3e-3, 2e-3, 1e-3])  # [s]
_SIGNS = np.array([1.0, -1.0, 1.0, -1.0, 1.0])
#: the coupled lag [s]: LAGS on the diagonal, ±0.6 ms off it
COUPLED = np.diag(LAGS) + 0.6e-3 * (np.ones((5, 5)) - np.eye(5)) * np.outer(_SIGNS, _SIGNS)
SUBSTEPS = 50
TRACKING = 400  # cycles after the handover
#: the ellipse through X_START fast enough to saturate the joints (period 0.7 s, 20 x 10 mm)
FAST = Ellipse(X_START, [0.02, 0.01], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 0.7)


def motion(lag: object | None, trajectory: object | None = FAST) -> ColdStart:
    ctrl = QPController(qpik.robots.paper_arm(), ControllerConfig(dt=DT, scale_weight=0.01))
    return ColdStart(ctrl, X_START, q=Q0, actuator_lag=lag, trajectory=trajectory, ramp_time=0.1)


def closed_loop(
    cold: ColdStart, T: np.ndarray
) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray, np.ndarray, MotionStep]], int]:
    """The move and ``TRACKING`` cycles on the plant ``T``, measured exactly (``x(q_a)``).

    Returns the actual joint positions (N+1, n), per cycle ``(q_cmd, v_prev, a_prev, out)``,
    and the handover index."""
    robot = cold.robot
    Tinv, h = np.linalg.inv(T), DT / SUBSTEPS
    q_a, w = Q0.copy(), np.zeros(5)
    q_cmd, v, a = Q0.copy(), np.zeros(5), np.zeros(5)
    qs, cycles, handover = [q_a.copy()], [], None
    for k in range(4000):
        out = cold.step(q_cmd, v, robot.position(q_a), a_prev=a, q_measured=q_a)
        cycles.append((q_cmd, v, a, out))
        if handover is None and out.phase is not MotionPhase.COLD_START:
            handover = k
        if handover is not None and k >= handover + TRACKING:
            break
        a, v = (out.v - v) / DT, out.v
        q_cmd = q_cmd + v * DT
        for _ in range(SUBSTEPS):
            q_a, w = q_a + h * w, w + h * (Tinv @ (v - w))
        qs.append(q_a.copy())
    assert handover is not None
    return np.array(qs), cycles, handover


def over_limits(q_a: np.ndarray, start: int) -> tuple[int, int]:
    """(velocity, acceleration) samples over the limits from sample ``start`` on: forward
    differences at dt from rest."""
    lim = qpik.robots.paper_arm().limits
    v = np.diff(q_a, axis=0) / DT
    a = np.diff(np.vstack([np.zeros((1, 5)), v]), axis=0) / DT
    tol = 1.0 + 1e-9
    return (
        int(np.sum(np.abs(v[start:]) > lim.v_max * tol)),
        int(np.sum(np.abs(a[start:]) > lim.a_max * tol)),
    )


def test_the_reported_step_is_the_command_sent() -> None:
    """With the model on, ``out.step`` describes ``out.v`` (in its own box, the command's box
    at the cycle's state, its status not ``OPTIMAL`` at an edge); ``out.plan_step`` is the plan's
    QP, whose velocity the compensation changes; ``clipped`` says when the box cut the
    compensated command (the test's own lag's inverse of ``out.plan_step.v``; within the reduced
    limits it does not here)."""
    cold = motion(LAGS)
    ctrl = cold.controller
    _, cycles, handover = closed_loop(cold, np.diag(LAGS))
    alpha = np.exp(-DT / LAGS)
    alpha_r = float(np.exp(-DT / LAGS.max()))
    w_hat, w_ref = np.zeros(5), np.zeros(5)
    differs = edges = 0
    for q, v_prev, a_prev, out in cycles:
        w_hat = alpha * w_hat + (1.0 - alpha) * v_prev  # the lag of the command sent last
        if out.step is None:
            continue
        assert out.plan_step is not None
        np.testing.assert_array_equal(out.step.v, out.v)
        box = ctrl.box(q, v_prev, a_prev)
        np.testing.assert_array_equal(out.step.box.lo, box.lo)
        np.testing.assert_array_equal(out.step.box.hi, box.hi)
        assert box.contains(out.v)
        at_edge = np.any((out.v <= box.lo + 1e-9) | (out.v >= box.hi - 1e-9))
        if at_edge:
            assert out.step.status is not StepStatus.OPTIMAL
        w_ref = alpha_r * w_ref + (1.0 - alpha_r) * out.plan_step.v
        command = (w_ref - alpha * w_hat) / (1.0 - alpha)
        np.testing.assert_allclose(np.clip(command, box.lo, box.hi), out.v, rtol=0, atol=1e-9)
        assert out.clipped == bool(np.any(np.abs(command - out.v) > 1e-9))
        differs += bool(np.max(np.abs(out.plan_step.v - out.v)) > 1e-6)
        edges += bool(at_edge)
    assert differs > len(cycles) // 2  # the compensation changes the plan's velocity
    assert edges > 0  # the fast ellipse saturates: some commands are at the box's edge
    assert any(out.phase is not MotionPhase.COLD_START for *_, out in cycles[handover:])


def test_tracking_on_a_coupled_lag_stays_within_the_actual_limits() -> None:
    """The saturated ellipse after the handover with the plant's own coupled lag as the
    model: no actual sample over ``v_max`` or ``a_max``, in the move or the tracking."""
    q_a, _, handover = closed_loop(motion(COUPLED), COUPLED)
    assert over_limits(q_a, 0) == (0, 0)
    assert q_a.shape[0] > handover + TRACKING  # the tracking cycles ran


def test_without_the_model_the_coupled_plant_overshoots_in_tracking() -> None:
    """The same loop with the command taken for the motion: the actual velocity goes past
    ``v_max`` after the handover (what the model prevents above)."""
    q_a, cycles, handover = closed_loop(motion(None), COUPLED)
    assert over_limits(q_a, handover)[0] > 20
    # without a model the step is the QP's own: no plan step beside it, nothing clipped
    assert all(out.plan_step is None and not out.clipped for *_, out in cycles)
    assert all(out.step is None or out.step.v is out.v for *_, out in cycles)


def executed_deviation(cold: ColdStart, q_a: np.ndarray, cycles: list, handover: int) -> float:  # type: ignore[type-arg]
    """Largest distance [m] of ``x(q_a)`` from the planned segment ``x(q_home) → X_START``,
    from the first move cycle to the arrival (the first sample at or after the handover within
    0.1 mm of the target)."""
    robot = cold.robot
    kinds = [out.kind for *_, out in cycles]
    start = next(i for i, k in enumerate(kinds) if k is CommandKind.QP)
    x = np.array([robot.position(q) for q in q_a])
    near = np.flatnonzero(np.linalg.norm(x[handover:] - X_START, axis=1) < 1e-4)
    arrived = handover + int(near[0])
    assert cold.q_home is not None
    p0 = robot.position(cold.q_home)
    return float(segment_distance(x[start : arrived + 1], p0, X_START).max())


def test_an_identified_lag_holds_the_line_as_the_true_one() -> None:
    """``actuator_lag="identify"`` on the per-joint lag plant: the excitation's regression
    finds ``T`` within 2 % (the plant's Euler substeps and the central difference bias it by
    ~0.5 %), and the executed line deviates at most 1.5x as much as with the true ``T``, with
    no actual sample over the limits; without a model it deviates > 10x more."""
    T = np.diag(LAGS)
    runs = {}
    for lag in (LAGS, "identify", None):
        cold = motion(lag, trajectory=None)
        q_a, cycles, handover = closed_loop(cold, T)
        assert cold.status is MotionStatus.CONVERGED
        assert over_limits(q_a, 0) == (0, 0)
        runs[str(lag)] = (cold, executed_deviation(cold, q_a, cycles, handover), cycles)
    ident, dev_ident, cycles = runs["identify"]
    assert ident.actuator is not None
    np.testing.assert_allclose(ident.actuator.time_constants, LAGS, rtol=0.02)
    identifying = [out for *_, out in cycles if out.kind is CommandKind.IDENTIFY]
    assert len(identifying) == IDENTIFY_CYCLES
    assert all(out.status is MotionStatus.IDENTIFYING for out in identifying)
    dev_true = runs[str(LAGS)][1]
    assert dev_ident <= 1.5 * dev_true
    assert runs["None"][1] > 10 * dev_true


def test_identify_needs_the_measured_joints() -> None:
    cold = motion("identify", trajectory=None)
    with pytest.raises(InvalidInputError, match="q_measured"):
        cold.step(Q0, np.zeros(5))
    assert cold.identifying  # nothing changed: the next cycle still identifies
    with pytest.raises(InvalidInputError, match="reference_lag"):
        motion_with(actuator_lag="identify", reference_lag=-1.0)


def motion_with(**options: object) -> ColdStart:
    ctrl = QPController(qpik.robots.paper_arm(), ControllerConfig(dt=DT))
    return ColdStart(ctrl, X_START, q=Q0, **options)


def test_a_scenario_identifies_the_plants_lag() -> None:
    """``[cold_start] actuator_lag = "identify"`` on the paper's plant (5 ms on every joint,
    noise off): the move converges with no actual sample over the limits, and the end effector
    leaves the line by no more than the excitation moves it: each joint's excursion
    ``|∫c| ≤ A/(π f)`` with ``A = 0.1 min(v_max, a_max/(2π f))`` = 6.4e-3 rad/s at
    ``f`` = 25 Hz, i.e. 8.1e-5 rad, times ``n`` and the arm's reach 0.135 m: 55 µm."""
    from qpik.sim.metrics import compute_metrics
    from qpik.sim.scenario import load_scenario
    from qpik.sim.simulate import simulate

    sc = load_scenario().replace(
        plant={"noise_std": 0.0},
        tracking={"duration": 0.2},
        cold_start={"actuator_lag": "identify"},
    )
    log = simulate(sc)
    m = compute_metrics(log, sc.build_robot(), sync_tolerance=sc.metrics.sync_tolerance)
    assert log.info.get("cold_start_status") == "converged"
    assert m.total_over_limits == 0
    f = 3 / 0.12
    excursion = 0.1 * min(1.0, 10.0 / (2 * np.pi * f)) / (np.pi * f)
    assert m.max_path_deviation <= 5 * 0.135 * excursion
