"""The certification campaign: its checker catches what it must, and a quick campaign passes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from experiments import certify, certify_plan, certify_report
from experiments import certify_check as cc
from qpik import joint_box
from qpik.robots import paper_arm

DT = 4e-3  # [s]


def _stop_distance(v: float, a: float, dt: float) -> float:
    """The sampled stop simulated step by step: one step at v, then v - a dt, ... while > 0."""
    total, speed = 0.0, v
    while speed > 0:
        total += speed * dt
        speed -= a * dt
    return total


@pytest.mark.parametrize("v", [0.0, 0.3, 1.0, 2.345, 7.0])
def test_braking_distance_is_the_simulated_stop(v: float) -> None:
    a = 12.5
    got = cc.braking_distance(np.array([v]), np.array([a]), DT)[0]
    assert got == pytest.approx(_stop_distance(v, a, DT), rel=1e-12, abs=1e-15)


def test_braking_speed_inverts_the_simulated_stop() -> None:
    a = np.full(5, 7.0)
    room = np.array([0.0, 1e-5, 0.01, 0.3, np.inf])
    v = cc.braking_speed(room, a, DT)
    assert v[-1] == np.inf
    for k in range(4):  # the largest speed that stops within the room: a bit more does not
        assert _stop_distance(v[k], 7.0, DT) <= room[k] + 1e-15
        assert _stop_distance(v[k] * (1 + 1e-9) + 1e-12, 7.0, DT) > room[k]


def test_the_checkers_box_is_the_controllers_without_jerk() -> None:
    """Two implementations of docs/design.md §5 (bisection here, the closed-form inverse there)
    agree on random states inside, at and outside the limits, slow and too fast."""
    robot = paper_arm()
    lim = robot.limits
    rng = np.random.default_rng(3)
    span = lim.q_max - lim.q_min
    q = rng.uniform(lim.q_min - 0.1 * span, lim.q_max + 0.1 * span, (400, robot.n))
    q[::7] = np.where(rng.random(robot.n) < 0.5, lim.q_min, lim.q_max)
    vp = rng.uniform(-1.3, 1.3, (400, robot.n)) * lim.v_max
    limits = {k: getattr(lim, k) for k in ("q_min", "q_max", "v_max", "a_max")}
    lo, hi = cc.box(q, vp, limits, DT)
    for k in range(400):
        b = joint_box(q[k], vp[k], DT, lim)
        np.testing.assert_allclose(lo[k], b.lo, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(hi[k], b.hi, rtol=1e-12, atol=1e-12)


def _record(n: int = 2, steps: int = 4) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """A hand-made episode on 2 joints far from their position limits at rest: the box is
    ``±a_max dt = ±0.04`` rad/s; J = I, u = 0.01, z = 0: the closed form is u/(1 + λ²)."""
    lam = 0.1
    lim = {
        "q_min": np.full(n, -1.0),
        "q_max": np.full(n, 1.0),
        "v_max": np.full(n, 1.0),
        "a_max": np.full(n, 10.0),
        "j_max": np.full(n, 1e4),
    }
    cf = 0.01 / (1 + lam**2)
    rec = {
        "q": np.zeros((steps, n)),
        "v_prev": np.zeros((steps, n)),
        "a_prev": np.zeros((steps, n)),
        "v": np.full((steps, n), cf),
        "status": np.zeros(steps, np.int8),
        "message": np.zeros(steps, bool),
        "fault": np.zeros(steps, bool),
        "relaxed": np.zeros((steps, n), bool),
        "J": np.tile(np.eye(n), (steps, 1, 1)),
        "u": np.full((steps, n), 0.01),
        "z": np.zeros((steps, n)),
    }
    spec = {"dt": DT, "jerk": False, "weighted": True, "viable": True, "damping": lam}
    return rec, lim, spec


def test_a_correct_episode_passes() -> None:
    rec, lim, spec = _record()
    counts = cc.judge(rec, lim, spec)
    assert counts["violations"] == 0 and counts["mislabelled"] == 0
    assert counts["optimal"] == 4 and counts["worst_optimal_error"] < 1e-15


@pytest.mark.parametrize(
    ("change", "violations", "mislabelled"),
    [
        ({"v": (0, 0, np.nan)}, 1, 1),  # non-finite command (and not the closed form)
        ({"v": (1, 1, 0.04 + 1e-8)}, 1, 1),  # outside the box (and then at no edge: OPTIMAL?)
        ({"v": (2, 0, 0.02)}, 0, 1),  # OPTIMAL, 0.01 rad/s from the closed form
        ({"status": (3, cc.CODES["bound_limited"])}, 0, 1),  # nothing active, cf inside
        ({"status": (0, cc.CODES["fallback"])}, 0, 1),  # FALLBACK without a message
        ({"fault": (1, True)}, 0, 1),  # an injected fault reported OPTIMAL
    ],
)
def test_the_checker_catches_each_defect(
    change: dict[str, tuple[Any, ...]], violations: int, mislabelled: int
) -> None:
    rec, lim, spec = _record()
    for key, (*index, value) in change.items():
        rec[key][tuple(index)] = value
    counts = cc.judge(rec, lim, spec)
    assert (counts["violations"], counts["mislabelled"]) == (violations, mislabelled)


def test_a_fallback_must_be_the_closed_form_scaled_into_the_box() -> None:
    rec, lim, spec = _record()
    rec["u"][:] = [0.1, 0.05]  # the closed form (0.099, 0.0495) leaves the 0.04 box
    cf = np.array([0.1, 0.05]) / (1 + 0.1**2)
    rec["status"][:] = cc.CODES["fallback"]
    rec["message"][:] = True
    rec["v"][:] = cf * 0.04 / cf[0]  # scaled uniformly about c = 0 until joint 0 meets 0.04
    assert cc.judge(rec, lim, spec)["mislabelled"] == 0
    rec["v"][2] = np.clip(cf, -0.04, 0.04)  # clipped, not scaled: not the fallback
    assert cc.judge(rec, lim, spec)["mislabelled"] == 1


def test_jerk_and_positions_are_checked() -> None:
    rec, lim, spec = _record()
    spec = {**spec, "jerk": True}
    rec["v"][1] = 0.04  # Δa = 0.04 / dt / dt ≈ 2500 rad/s³ ... within 1e4
    assert cc.judge(rec, lim, spec)["jerk_over"] == 0
    lim["j_max"] = np.full(2, 100.0)
    assert cc.judge(rec, lim, spec)["jerk_over"] == 4  # every step's Δa exceeds 100 rad/s³
    rec["relaxed"][:] = True  # flagged by the box: counted apart
    counts = cc.judge(rec, lim, spec)
    assert counts["jerk_over"] == 0 and counts["jerk_relaxed"] == 4
    rec, lim, spec = _record()
    rec["q"][3] = 1.0 - 1e-5  # at the limit with v > 0: the next position is over it
    counts = cc.judge(rec, lim, spec)
    assert counts["position_over"] == 1 and counts["violations"] == 1


def test_quick_campaign(tmp_path: Path) -> None:
    """Ten short episodes over every arm, form and faults: each step judged, none bad."""
    result = certify.run(tmp_path, True, episodes=10, steps=30)
    t = result["totals"]
    assert t["steps"] == 300
    assert t["violations"] == 0 and t["mislabelled"] == 0
    assert t["faults_injected"] >= 1
    assert set(result["per_form"]) == set(certify_plan.FORMS)
    assert (tmp_path / "certify.md").exists()
    assert len(list((tmp_path / "checkpoints" / "certify").glob("*.pkl"))) == 10
    docs = tmp_path / "guarantees.md"
    docs.write_text("# Title\n\nkept\n")
    certify_report.write_docs(
        docs, certify_report.docs_section(result, "python -m experiments.certify")
    )
    certify_report.write_docs(
        docs, certify_report.docs_section(result, "python -m experiments.certify --x")
    )
    text = docs.read_text()
    assert text.startswith("# Title\n\nkept\n") and text.count(certify_report.BEGIN) == 1
    assert "`python -m experiments.certify --x`" in text and "300 checked steps" in text
    assert "allotted to the solvers in proportion to their steps/s" in text  # says how
    equal = {**result, "allot": "episodes"}
    assert "the same number of episodes" in certify_report.docs_section(equal, "c")


def test_a_step_that_raises_is_a_violation_and_ends_the_episode(monkeypatch: Any) -> None:
    class Raising(certify.QPController):
        calls = 0

        def step(self, *args: Any, **kwargs: Any) -> Any:
            Raising.calls += 1
            if Raising.calls == 4:
                raise np.linalg.LinAlgError("SVD did not converge")
            return super().step(*args, **kwargs)

    monkeypatch.setattr(certify, "QPController", Raising)
    spec = certify.plan(1, 10, 0, ("daqp",))[0]
    row = certify.episode(spec)
    assert row["raised"] == 1 and row["steps"] == 4 and row["violations"] >= 1
    assert row["error"] == "step 3: LinAlgError: SVD did not converge"


def test_the_checkers_closed_form_is_dls_step() -> None:
    """docs/design.md §3 written twice: batched here, ``qpik.dls_step`` in the library."""
    from qpik import dls_step

    rng = np.random.default_rng(5)
    J, u, z = rng.normal(size=(50, 3, 7)), rng.normal(size=(50, 3)), rng.normal(size=(50, 7))
    for lam in (0.0, 1e-3, 0.1):
        got = cc.closed_form(J, u, z, lam)  # random J: full row rank, also at λ = 0
        want = np.array([dls_step(J[k], u[k], lam, z[k]) for k in range(50)])
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_braking_speed_without_its_guess_is_the_same(monkeypatch: Any) -> None:
    """A bracket that misses everywhere (its half-width negative) leaves every room to the
    full bisection: the same speeds, each the largest that stops within its room."""
    dt, m = 1e-3, np.arange(6.0)
    room = np.concatenate([9.0 * dt * dt * m * (m + 1) / 2, [1e-9, 0.02, 0.5, 2.0, 0.0, 7.0]])
    a = np.full(room.size, 9.0)
    fast = cc.braking_speed(room, a, dt)
    monkeypatch.setattr(cc, "BRACKET", -0.5)
    slow = cc.braking_speed(room, a, dt)
    np.testing.assert_array_equal(fast, slow)
    for k in range(room.size):  # the simulated sum of ~3000 steps rounds to ~1e-14 relative
        assert _stop_distance(fast[k], 9.0, dt) <= room[k] * (1 + 1e-13) + 1e-15
        assert _stop_distance(fast[k] * (1 + 1e-9) + 1e-12, 9.0, dt) > room[k]


def test_the_target_draws_are_those_of_a_step_by_step_loop() -> None:
    """The targets and fault flags drawn up front equal those of the loop they replace: at each
    step a new segment when the last one ended, then that step's fault draw."""
    robot, steps, dt = paper_arm(), 300, 4e-3
    fast = certify_plan.Target(robot, "paper_arm", steps, dt, np.random.default_rng(9), 0.05)
    rng, end = np.random.default_rng(9), -1
    lo, hi = certify_plan.joint_range(robot)
    scale = certify_plan.reach("paper_arm")
    for k in range(steps):
        if k >= end:
            end = k + int(rng.integers(steps // 8, steps // 2))
            pose = robot.pose(rng.uniform(lo, hi))
            if rng.random() < 0.2:
                d = rng.normal(size=3)
                center = 1.3 * scale * d / np.linalg.norm(d)
            else:
                center = pose[:3, 3]
            amp, omega = rng.uniform(0, 0.1, 3) * scale, rng.uniform(0, np.pi)
            phase = rng.uniform(0, 2 * np.pi, 3)
        armed = rng.random() < 0.05
        arg = omega * k * dt + phase
        assert fast.armed[k] == armed
        np.testing.assert_allclose(fast.xd[k], center + amp * np.sin(arg), rtol=0, atol=1e-15)
        np.testing.assert_allclose(fast.xd_dot[k], amp * omega * np.cos(arg), atol=1e-15)
        np.testing.assert_array_equal(fast.rot[k], pose[:3, :3])


def test_episodes_are_allotted_for_equal_time() -> None:
    """``allot="time"``: each solver's share of the episodes is its share of the summed speeds
    (to one episode), each cycles all its arm x form pairs, and about one in FAULT_EVERY
    episodes is faulty; ``allot="episodes"``: every solver the same number."""
    solvers = ("daqp", "proxqp", "osqp")
    specs = certify_plan.plan(2000, 10, 1, solvers)
    total = sum(certify_plan.SPEED[s] for s in solvers)
    for s in solvers:
        mine = [p for p in specs if p["solver"] == s]
        assert abs(len(mine) - 2000 * certify_plan.SPEED[s] / total) <= 1
        pairs = {(p["arm"], p["form"]) for p in mine[:15]}
        assert len(pairs) == 15  # the first 15 of a solver: every arm x form once
        assert len({(p["arm"], p["form"]) for p in mine if p["fault"]}) == 15 or len(mine) < 200
    assert abs(sum(p["fault"] for p in specs) / 2000 - 1 / certify_plan.FAULT_EVERY) < 0.03
    equal = certify_plan.plan(90, 10, 1, solvers, "episodes")
    assert {s: sum(p["solver"] == s for p in equal) for s in solvers} == dict.fromkeys(solvers, 30)
    with pytest.raises(certify.ConfigError, match="allot='fast'"):
        certify_plan.plan(1, 10, 1, solvers, "fast")


def test_address_names_the_cluster_of_the_backend(monkeypatch: Any) -> None:
    """``--address`` reaches experiments.cluster as the backend's variable; without a cluster
    backend it is refused before any work."""
    seen: dict[str, str] = {}
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "")  # restored after the test

    def stub(*args: Any, **kwargs: Any) -> Any:
        import os

        seen["address"] = os.environ["DASK_SCHEDULER_ADDRESS"]
        raise certify.ConfigError("stop here")

    monkeypatch.setattr(certify, "run", stub)
    argv = ["--backend", "dask", "--address", "tcp://10.0.0.5:8786", "--quiet"]
    assert certify.main(argv) == 2
    assert seen == {"address": "tcp://10.0.0.5:8786"}
    with pytest.raises(SystemExit):
        certify.main(["--backend", "loky", "--address", "tcp://10.0.0.5:8786", "--quiet"])
