"""``qpik.check_limits`` on the Franka Panda with its published limits, at 1 kHz.

qpik's QP controller (``use_jerk = true``) must show zero samples over any position, velocity,
acceleration or jerk limit, commanded and actual, on the default scenario moved to the Panda
and from seeded Monte Carlo home poses. The full study, baselines included, is
``python -m experiments.panda_limits``; here a handful of runs with 1 s of tracking.
"""

from __future__ import annotations

import numpy as np
import pytest

import qpik
from experiments.panda_limits import WORKSPACE_TRAJECTORY, monte_carlo_homes, panda_scenario
from qpik.sim.metrics import check_limits
from qpik.sim.simulate import simulate

PANDA = qpik.robots.panda()
TRACK = {"duration": 1.0}  # [s] of tracking after the cold start (CI size)


def test_check_limits_is_exported() -> None:
    assert qpik.check_limits is check_limits
    assert "check_limits" in qpik.__all__


def test_the_panda_scenario_uses_the_published_limits() -> None:
    robot = panda_scenario().build_robot()
    assert robot.limits == PANDA.limits  # not the default scenario's paper-arm limits
    assert panda_scenario().controller.use_jerk


def _assert_zero_violations(log) -> None:  # type: ignore[no-untyped-def]
    report = check_limits(log, PANDA)
    assert set(report.counts) == {
        f"{q}_{s}"
        for q in ("position", "velocity", "acceleration", "jerk")
        for s in ("commanded", "actual")
    }  # jerk checked too (the Panda publishes it)
    assert report.ok, report.violations[:5]
    # the run came close enough to the limits for the check to mean something
    assert report.peaks["velocity_commanded"] > 0.05 * float(PANDA.limits.v_max.min())


def test_qpik_on_the_panda_default_scenario_has_zero_violations() -> None:
    log = simulate(panda_scenario(trajectory=WORKSPACE_TRAJECTORY, tracking=TRACK))
    assert log.info["cold_start_status"] == "converged"
    _assert_zero_violations(log)


@pytest.mark.parametrize("i", range(3))
def test_qpik_from_monte_carlo_homes_has_zero_violations(i: int) -> None:
    home = monte_carlo_homes(3)[i]  # seeded: uniform in the joint range less 0.2 rad per side
    # cold start capped at 3 s (default 10 s) to keep CI short; the capped runs still
    # execute every step under the bounds, and the experiment runs them uncapped
    sc = panda_scenario(
        trajectory=WORKSPACE_TRAJECTORY,
        cold_start={"q_home": home, "time_cap": 3.0},
        tracking=TRACK,
        seed=i,
    )
    _assert_zero_violations(simulate(sc))


def test_the_checker_reports_one_injected_jerk_sample() -> None:
    """Negative control on a clean Panda log: one command nudged so that its jerk, and only
    its jerk, exceeds j_max (velocity and acceleration stay far inside)."""
    log = simulate(panda_scenario(trajectory=WORKSPACE_TRAJECTORY, tracking={"duration": 0.1}))
    k, joint = log.n_steps - 10, 1  # in the tracking phase, where accelerations are small
    dt, j_max = log.dt, float(PANDA.limits.j_max[joint])
    v = log.v_cmd.copy()
    v[k, joint] += 1.5 * j_max * dt**2  # a = Δv/dt jumps by 1.5 j_max dt, then back
    bad = type(log)(**{**log.__dict__, "v_cmd": v})
    report = check_limits(bad, PANDA)
    jerks = [x for x in report.violations if x.quantity == "jerk" and x.source == "commanded"]
    assert {(x.index, x.joint) for x in jerks} <= {(k, joint), (k + 1, joint), (k + 2, joint)}
    assert (k, joint) in {(x.index, x.joint) for x in jerks}
    assert report.counts["velocity_commanded"] == report.counts["acceleration_commanded"] == 0
    assert np.isclose(abs(jerks[0].limit), j_max)
