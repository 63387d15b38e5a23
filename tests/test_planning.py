"""Planning over control cycles (qpik.motion.planning): bounded work per step(), the same plan as
in one call, an unreachable start reported early, and the compiled IK update.

The work of a cycle is counted from outside the planner: the forward kinematics passes of the
robot and the joint-path samples of the spline, per ``step()`` call (not wall time).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from conftest import joint_limit_violations

import qpik
from qpik import ControllerConfig, InvalidInputError, QPController
from qpik.motion import ColdStart, MotionPhase, MotionStatus
from qpik.motion import line as line_module
from qpik.motion.ik_step import clamped_dls_step
from qpik.motion.line import _clamped_step
from qpik.motion.planner import GRID
from qpik.sim.scenario import chain_reach

DT = 1e-3  # [s]
Q0, X_START = np.full(5, 0.5), np.array([0.070, 0.030, 0.060])  # the paper arm's default move


class Counter:
    """Counts the robot's forward passes and the spline's evaluated points."""

    def __init__(self, robot: Any, monkeypatch: pytest.MonkeyPatch) -> None:
        self.passes = 0
        self.points = 0
        for name in ("position", "position_and_jacobian", "kinematics"):
            original = getattr(robot, name)
            monkeypatch.setattr(robot, name, self._count(original), raising=False)
        make = line_module.JointLinePath.spline
        counter = self

        def spline(path: Any) -> Any:
            inner = make(path)

            class Counted:
                x = inner.x
                c = inner.c

                def __call__(self, s: Any, nu: int = 0) -> Any:
                    counter.points += int(np.size(s))
                    return inner(s, nu)

            return Counted()

        monkeypatch.setattr(line_module.JointLinePath, "spline", spline)

    def _count(self, fn: Any) -> Any:
        def counted(*args: Any, **kw: Any) -> Any:
            self.passes += 1
            return fn(*args, **kw)

        return counted

    def take(self) -> tuple[int, int]:
        out = (self.passes, self.points)
        self.passes = self.points = 0
        return out


def drive(motion: ColdStart, q0: np.ndarray, counter: Counter | None = None, limit: int = 20_000):  # type: ignore[no-untyped-def]
    q, v, a = q0.copy(), np.zeros(q0.size), np.zeros(q0.size)
    qs, vs, outs, work = [q.copy()], [], [], []
    for _ in range(limit):
        if counter is not None:
            counter.take()
        out = motion.step(q, v, a_prev=a)
        if counter is not None:
            work.append(counter.take())
        outs.append(out)
        if out.phase is not MotionPhase.COLD_START:
            break
        a, v = (out.v - v) / DT, out.v
        q = q + v * DT
        qs.append(q.copy())
        vs.append(v.copy())
    return np.array(qs), np.array(vs), outs, work


def controller(robot: Any) -> QPController:
    return QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01, use_jerk=True))


def test_planning_work_per_step_is_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without ``q`` the move is planned over cycles: no planning cycle does more than
    ``planning_budget`` forward passes (one per IK iteration) plus the one of the cycle's own
    measurement, nor evaluates the joint path at more than two grids' worth of points (one
    timing stage); the arm holds rest meanwhile, the status reads ``planning``."""
    robot = qpik.robots.paper_arm()
    budget = 8
    motion = ColdStart(controller(robot), X_START, planning_budget=budget, planning_time=None)
    counter = Counter(robot, monkeypatch)
    _, _, outs, work = drive(motion, Q0, counter)
    hold = [k for k, o in enumerate(outs) if o.kind.value == "hold"]
    assert len(hold) > 10 and hold == list(range(len(hold)))  # planned over many cycles first
    passes = [work[k][0] for k in hold]
    points = [work[k][1] for k in hold]
    assert max(passes) <= budget + 1  # + the cycle's own x(q)
    assert max(points) <= 2 * (GRID + 1)
    assert sum(p > 0 for p in points) >= 5  # the timing too is spread over cycles
    assert all(outs[k].status is MotionStatus.PLANNING for k in hold[:-1])
    assert all(not np.any(outs[k].v) for k in hold)
    assert all(outs[k].plan_time > 0.0 for k in hold)
    assert motion.info()["plan_cycles"] == len(hold)
    assert motion.info()["plan_time"] > 0.0
    assert outs[-1].phase is not MotionPhase.COLD_START  # the move then ran to the handover
    assert motion.status is MotionStatus.CONVERGED


def test_the_plan_over_cycles_is_the_plan_in_one_call() -> None:
    """The incremental plan is the same computation: the same duration and joint path as
    planning at construction, and the move after it stays on the line within every bound."""
    robot = qpik.robots.paper_arm()
    at_once = ColdStart(controller(robot), X_START, q=Q0)
    spread = ColdStart(controller(robot), X_START, planning_budget=3)
    qs, vs, _, _ = drive(spread, Q0)
    assert spread.duration == at_once.duration
    q_ref = at_once.plan.joint_reference
    for tau in np.linspace(0.0, at_once.duration, 7):
        assert np.array_equal(spread.plan.joint_reference(tau)[0], q_ref(tau)[0])
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    assert all(c == 0 for c in counts.values()), counts


@pytest.mark.parametrize("arm", ["paper_arm", "panda"])
def test_an_unreachable_start_is_reported_early(arm: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A start 1.5x the arm's reach from its base: the line's continuation stops at its first
    unreachable point, so the status reads ``line_infeasible`` within 50 cycles (50 ms of a
    1 kHz loop) of bounded work each, while the arm holds; then the joint-space fallback runs
    inside every bound. The work budget alone bounds a cycle here (``planning_time=None``), so
    the count of cycles does not depend on how fast this machine runs them (with a cold numba
    cache the first pieces compile, and a wall-time budget would spread them over more
    cycles)."""
    robot = qpik.robots.BUILTIN[arm]()
    q0 = np.clip(np.full(robot.n, 0.4), robot.limits.q_min + 0.1, robot.limits.q_max - 0.1)
    x0 = robot.position(q0)
    base = robot.base[:3, 3]
    far = base + 1.5 * chain_reach(robot) * (x0 - base) / np.linalg.norm(x0 - base)
    motion = ColdStart(controller(robot), far, time_cap=0.5, planning_time=None)
    counter = Counter(robot, monkeypatch)
    qs, vs, outs, work = drive(motion, q0, counter)
    first = next(k for k, o in enumerate(outs) if o.status is MotionStatus.LINE_INFEASIBLE)
    assert first < 50, first
    assert all(o.status is MotionStatus.PLANNING for o in outs[:first])
    assert not motion.plan.feasible and "not reachable" in motion.plan.reason
    hold = [k for k, o in enumerate(outs) if o.kind.value == "hold"]
    assert max(work[k][0] for k in hold) <= motion.planning_budget + 1
    assert any(o.kind.value == "joint_move" for o in outs)
    counts = joint_limit_violations(qs, vs, robot.limits, DT)
    assert all(c == 0 for c in counts.values()), counts


def test_a_moving_start_brakes_before_it_plans() -> None:
    robot = qpik.robots.paper_arm()
    motion = ColdStart(controller(robot), X_START)
    v0 = np.full(5, 0.05)
    out = motion.step(Q0, v0, a_prev=np.zeros(5))
    assert out.kind.value == "brake" and out.status is MotionStatus.WORKING and out.plan_time == 0
    assert np.all(np.abs(out.v) < np.abs(v0))


@pytest.mark.parametrize("budget", [0, -1, 1.5, True, "8"])
def test_a_bad_planning_budget_is_rejected(budget: object) -> None:
    robot = qpik.robots.paper_arm()
    with pytest.raises(InvalidInputError, match="planning_budget"):
        ColdStart(controller(robot), X_START, planning_budget=budget)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="planning_time"):
        ColdStart(controller(robot), X_START, planning_time=-1e-3)


def test_the_compiled_ik_update_is_the_python_one() -> None:
    """The compiled clamped DLS update against the plain-Python loop, on random states where
    up to all joints clamp (the box of half-width ``r`` around ``q``)."""
    rng = np.random.default_rng(7)
    clamped_any = 0
    for _ in range(300):
        n, m = int(rng.integers(2, 8)), 3
        q = rng.uniform(-1, 1, n)
        jac = rng.normal(size=(m, n)) * 0.1
        e, z = rng.normal(size=m) * 0.05, rng.normal(size=n) * 0.1
        r = rng.uniform(0.0, 0.5, n)
        lo, hi = q - r, q + rng.uniform(0.0, 0.5, n)
        dq = np.empty(n)
        assert clamped_dls_step(q, jac, e, z, lo, hi, 1e-2, dq)
        ref = _clamped_step(q, jac, e, z, lo, hi, 1e-2)
        assert np.allclose(dq, ref, rtol=1e-10, atol=1e-12)
        clamped_any += bool(np.any((q + dq <= lo + 1e-15) | (q + dq >= hi - 1e-15)))
    assert clamped_any > 50
