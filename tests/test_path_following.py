"""The path-following gate of the online cold start (opt-in: ``path_tolerance``, ``max_lead``).

On an ideal plant the measured state follows the reference, so the gate never acts and the
move is the same, command for command; a measured deviation from the line slows and then holds
the path clock, and the plan's lead over the measured progress holds it too.
"""

from __future__ import annotations

import numpy as np
import pytest

import qpik
from qpik import ControllerConfig, InvalidInputError, QPController
from qpik.motion import ColdStart, MotionPhase

DT = 1e-3  # [s]
Q0, X_START = np.full(5, 0.5), np.array([0.070, 0.030, 0.060])


def controller() -> QPController:
    return QPController(qpik.robots.paper_arm(), ControllerConfig(dt=DT, scale_weight=0.01))


def drive(motion: ColdStart, offset=None, cycles: int = 3000):  # type: ignore[no-untyped-def]
    """The ideal loop; ``offset(k, x)`` shifts the measurement of cycle ``k`` [m]."""
    robot = motion.robot
    q, v, a = Q0.copy(), np.zeros(5), np.zeros(5)
    vs, progress = [], []
    for k in range(cycles):
        x = robot.position(q)
        out = motion.step(q, v, x + (0.0 if offset is None else offset(k, x)), a_prev=a)
        vs.append(out.v)
        progress.append(out.progress)
        if out.phase is not MotionPhase.COLD_START:
            break
        a, v = (out.v - v) / DT, out.v
        q = q + v * DT
    return np.array(vs), np.array(progress)


def test_on_the_ideal_plant_the_gate_changes_nothing() -> None:
    plain = ColdStart(controller(), X_START, q=Q0)
    gated = ColdStart(controller(), X_START, q=Q0, path_tolerance=5e-5, max_lead=1e-3)
    v_plain, p_plain = drive(plain)
    v_gated, p_gated = drive(gated)
    assert v_plain.shape == v_gated.shape
    assert np.array_equal(v_plain, v_gated) and np.array_equal(p_plain, p_gated)


def lateral(x_start: np.ndarray, size: float):  # type: ignore[no-untyped-def]
    """A measurement offset of ``size`` [m] perpendicular to the line, in cycles 200–299."""
    robot = qpik.robots.paper_arm()
    d = x_start - robot.position(Q0)
    normal = np.cross(d, [0.0, 0.0, 1.0])
    normal /= np.linalg.norm(normal)
    return lambda k, x: size * normal if 200 <= k < 300 else 0.0


def test_a_measured_deviation_holds_the_clock() -> None:
    """0.2 mm off the line in the measurement (4 δ_0 with δ_0 = 0.05 mm), from cycle 200: with
    the gate the clock holds while the feedback brings the measured state back within 2 δ_0
    (a first-order loop at K = 50 1/s takes ln 2 / K ≈ 14 ms for half the error), so it has
    advanced less after 100 cycles; without the gate it runs on."""
    offset = lateral(X_START, 2e-4)
    _, p_off = drive(ColdStart(controller(), X_START, q=Q0), offset)
    _, p_on = drive(ColdStart(controller(), X_START, q=Q0, path_tolerance=5e-5), offset)
    assert np.all(np.diff(p_on[200:210]) == 0.0)
    assert np.all(np.diff(p_off[200:210]) > 0.0)
    assert p_on[299] - p_on[200] < p_off[299] - p_off[200]
    assert p_on[-1] == p_off[-1] == 1.0  # both moves end


def test_a_lead_over_the_measured_progress_holds_the_clock() -> None:
    """A measurement 1 mm behind on the line: the plan leads by more than ``max_lead``."""
    robot = qpik.robots.paper_arm()
    d = X_START - robot.position(Q0)
    d /= np.linalg.norm(d)

    def behind(k: int, x: np.ndarray) -> np.ndarray | float:
        return -1e-3 * d if 200 <= k < 300 else 0.0

    _, p_off = drive(ColdStart(controller(), X_START, q=Q0), behind)
    _, p_on = drive(ColdStart(controller(), X_START, q=Q0, max_lead=5e-4), behind)
    assert np.all(np.diff(p_on[200:205]) == 0.0)  # until the feedback halves the lead
    assert np.all(np.diff(p_off[200:205]) > 0.0)
    assert p_on[299] - p_on[200] < p_off[299] - p_off[200]


@pytest.mark.parametrize("name", ["path_tolerance", "max_lead"])
def test_bad_gate_values_are_rejected(name: str) -> None:
    with pytest.raises(InvalidInputError, match=name):
        ColdStart(controller(), X_START, **{name: -1e-4})
