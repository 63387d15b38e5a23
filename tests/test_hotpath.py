"""The fused hot path (qpik.hotpath) against the general numpy path it stands in for.

Tolerances. The hot path forms the same matrices in another order (no BLAS), from the compiled
kinematics (pivoted Gram–Schmidt ∇w, error ~ε·cond(J) instead of the trace form's ε·cond(J)²),
so values differ by rounding amplified by the QP's conditioning: with λ ≥ 1e-3 m and
‖J‖ ≤ 1 m, cond(P) ≤ 1e6 and |v| ≤ ~10 rad/s, i.e. ≲ 1e6 · 1e-16 · 10 = 1e-9 rad/s for the
direct solvers (daqp, closed form); 1e-6 rad/s is docs/design.md §4's accuracy for the
iterative ones (proxqp, osqp). The joint box is one source (qpik.compiled.box) run compiled
on scalars and by qpik.bounds on numpy vectors: equal bit for bit.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata

import numpy as np
import pytest
from conftest import offset_chain, random_q

import qpik
from qpik import ControllerConfig, DLSController, QPController, StepStatus, bounds, hotpath
from qpik.bounds import joint_box
from qpik.compiled import box, qp_kernels, step_kernels
from qpik.controller import task_progress_ratio
from qpik.qp import weighted_qp
from qpik.robots import BUILTIN
from qpik.testing import general_path

pytestmark = pytest.mark.skipif(
    not hotpath.HAVE_NUMBA, reason="the hot path needs numba (qpik[fast]); general path only"
)

DIRECT_TOL = 1e-9  # [rad/s] daqp and the closed form (module doc)
ITERATIVE_TOL = 1e-6  # [rad/s] proxqp, osqp (docs/design.md §4)
FAST = [s for s in hotpath.FAST_SOLVERS if s in qpik.available_solvers()]


def _pair(cls, robot, cfg, monkeypatch):  # type: ignore[no-untyped-def]
    """The same controller twice: with the hot path, and forced onto the general path."""
    hot = cls(robot, cfg)
    with general_path():
        general = cls(robot, cfg)
    assert hot.engine != "numpy" and general.engine == "numpy"
    return hot, general


def _states(robot, rng, count):  # type: ignore[no-untyped-def]
    """Random ``(q, v_prev, u, a_prev)``: inside, near/beyond a limit, fast; bounds often active."""
    lim = robot.limits
    for i in range(count):
        q = random_q(robot, rng, margin=0.02)
        kind = i % 4
        if kind == 1:  # a joint at or just beyond a position limit
            j = rng.integers(robot.n)
            edge = lim.q_max[j] if rng.random() < 0.5 else lim.q_min[j]
            if np.isfinite(edge):
                q[j] = edge + rng.uniform(-0.02, 0.02)
        v_prev = rng.uniform(-0.9, 0.9, robot.n) * lim.v_max
        if kind == 2:  # faster than v_max on one joint
            v_prev[rng.integers(robot.n)] *= 1.3
        u = rng.normal(size=3) * (0.5 if kind != 3 else 0.005)  # [m/s]
        a_prev = rng.normal(size=robot.n) * lim.a_max * 0.5
        yield q, v_prev, u, a_prev


def _assert_same_box(a, b) -> None:  # type: ignore[no-untyped-def]
    """One source run two ways (compiled per joint, numpy on vectors): bit for bit."""
    np.testing.assert_array_equal(a.lo, b.lo)
    np.testing.assert_array_equal(a.hi, b.hi)
    np.testing.assert_array_equal(a.lo_source, b.lo_source)
    np.testing.assert_array_equal(a.hi_source, b.hi_source)
    np.testing.assert_array_equal(a.jerk_relaxed, b.jerk_relaxed)


CHAINS = {**{k: v for k, v in BUILTIN.items()}, "offset_modified": lambda: offset_chain("modified")}


@pytest.mark.parametrize("solver", FAST)
@pytest.mark.parametrize("arm", sorted(CHAINS))
def test_hot_qp_step_equals_the_general_path(solver: str, arm: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    robot = CHAINS[arm]()
    rng = np.random.default_rng(abs(hash((solver, arm))) % 2**32)
    tol = DIRECT_TOL if solver == "daqp" else ITERATIVE_TOL
    n_active = n_checked = 0
    for use_jerk in (False, True):
        cfg = ControllerConfig(solver=solver, nullspace_gain=50.0, damping=0.01, use_jerk=use_jerk)
        hot, general = _pair(QPController, robot, cfg, monkeypatch)
        for k, (q, v_prev, u, a_prev) in enumerate(_states(robot, rng, 24)):
            kwargs = {"a_prev": a_prev} if k % 2 else {}
            if k % 3 == 0:
                kwargs["damping"] = 0.02  # per-step override [m]
            z = rng.normal(size=robot.n) * 0.1 if k % 5 == 0 else None  # [rad/s]
            r_hot = hot.step(q, v_prev, u, z, **kwargs)
            r_gen = general.step(q, v_prev, u, z, **kwargs)
            assert isinstance(r_hot, hotpath.HotStepResult)
            _assert_same_box(r_hot.box, r_gen.box)
            assert r_hot.box.contains(r_hot.v) and np.all(np.isfinite(r_hot.v))
            if r_gen.status is StepStatus.FALLBACK:  # the general solver failed, hot did not
                continue
            n_checked += 1
            n_active += bool(r_gen.active.any())
            np.testing.assert_allclose(r_hot.v, r_gen.v, rtol=0, atol=tol)
            assert r_hot.status is r_gen.status, (k, r_hot.status, r_gen.status)
            np.testing.assert_array_equal(r_hot.active, r_gen.active)
            np.testing.assert_allclose(r_hot.x, r_gen.x, rtol=0, atol=1e-15)  # [m]
            assert r_hot.w == pytest.approx(r_gen.w, rel=1e-9, abs=1e-18)  # [m³]
            assert r_hot.unreachable is r_gen.unreachable and r_hot.scale == r_gen.scale == 1.0
    assert n_checked >= 40 and n_active >= 10  # bound-active states really were compared


def test_hot_dls_step_equals_the_general_path(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(11)
    for arm in sorted(CHAINS):
        robot = CHAINS[arm]()
        cfg = ControllerConfig(damping=0.01, nullspace_gain=50.0)
        hot, general = _pair(DLSController, robot, cfg, monkeypatch)
        for k, (q, v_prev, u, _a) in enumerate(_states(robot, rng, 20)):
            z = rng.normal(size=robot.n) * 0.1 if k % 3 == 0 else None
            r_hot, r_gen = hot.step(q, v_prev, u, z), general.step(q, v_prev, u, z)
            assert isinstance(r_hot, hotpath.HotStepResult)
            np.testing.assert_allclose(r_hot.v, r_gen.v, rtol=0, atol=DIRECT_TOL)
            assert r_hot.status is r_gen.status and r_hot.unreachable is r_gen.unreachable
            np.testing.assert_array_equal(r_hot.box.lo, r_gen.box.lo)  # unbounded: -inf
            np.testing.assert_array_equal(r_hot.active, r_gen.active)


def test_daqp_direct_is_bitwise_the_daqp_model(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The direct C calls and ``daqp.Model`` on the same buffers: one algorithm, bit for bit."""
    robot = qpik.robots.paper_arm()
    cfg = ControllerConfig(nullspace_gain=50.0)
    direct = QPController(robot, cfg)
    if direct.engine != "daqp-direct":
        pytest.skip(f"daqp {importlib.metadata.version('daqp')}: no direct binding")
    monkeypatch.setattr(hotpath, "direct_verified", lambda: False)
    model = QPController(robot, cfg)
    assert model.engine == "daqp-model"
    for q, v_prev, u, a_prev in _states(robot, np.random.default_rng(2), 40):
        a, b = direct.step(q, v_prev, u, a_prev=a_prev), model.step(q, v_prev, u, a_prev=a_prev)
        np.testing.assert_array_equal(a.v, b.v)
        assert a.status is b.status


def test_inputs_the_kernels_do_not_take_go_through_the_general_path(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    robot = qpik.robots.paper_arm()
    hot, general = _pair(QPController, robot, ControllerConfig(nullspace_gain=50.0), monkeypatch)
    q, v0, u = np.full(5, 0.3), np.zeros(5), np.array([0.01, 0.0, 0.01])
    ref = general.step(q, v0, u).v
    read_only = q.copy()
    read_only.flags.writeable = False
    strided = np.repeat(q, 2)[::2]
    for args in [
        (list(q), v0, u),
        (read_only, v0, u),
        (strided, v0, u),
        (q, v0, u.astype(np.float32)),
    ]:
        res = hot.step(*args)
        assert not isinstance(res, hotpath.HotStepResult)  # the general path ran it
        np.testing.assert_allclose(res.v, ref, rtol=0, atol=1e-6)
    # bad values raise the general path's errors, naming the field
    with pytest.raises(qpik.InvalidInputError, match="q must have shape"):
        hot.step(np.zeros(4), v0, u)
    with pytest.raises(qpik.InvalidInputError, match="u must be finite"):
        hot.step(q, v0, np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(qpik.InvalidInputError, match="v_prev must be finite"):
        hot.step(q, np.full(5, np.inf), u)
    with pytest.raises(qpik.InvalidInputError, match="a_prev"):
        hot.step(q, v0, u, a_prev=np.full(5, np.nan))
    with pytest.raises(qpik.InvalidInputError, match="damping"):
        hot.step(q, v0, u, damping=-1.0)
    with pytest.raises(qpik.InvalidInputError, match="nullspace_gain"):
        hot.step(q, v0, u, nullspace_gain=float("nan"))
    dls = DLSController(robot, ControllerConfig())
    with pytest.raises(qpik.InvalidInputError, match="z must have shape"):
        dls.step(q, v0, u, np.zeros(4))


@pytest.mark.parametrize(
    "cfg",
    [
        {"priority": "strict", "solver": "osqp"},
        {"fast_path": False},
        {"solver": "quadprog"},
    ],
)
def test_other_configurations_have_no_hot_path(cfg: dict) -> None:
    if cfg.get("solver", "daqp") not in qpik.available_solvers():
        pytest.skip("solver not installed")
    assert QPController(qpik.robots.paper_arm(), ControllerConfig(**cfg)).engine == "numpy"


def test_the_strict_form_is_only_in_step_general() -> None:
    """``step`` (the weighted form's fused step) declines a strict controller's step; the
    controller sends it to ``step_general`` (the compiled cascade)."""
    ctrl = QPController(qpik.robots.paper_arm(), ControllerConfig(priority="strict"))
    q, v0, u = np.full(5, 0.3), np.zeros(5), np.array([0.01, 0.0, 0.01])
    assert ctrl.engine != "numpy" and ctrl._hot.step(q, v0, u, None, None, None, None) is None
    if ctrl.engine == "daqp-direct":
        assert isinstance(ctrl.step(q, v0, u), hotpath.HotStepResult)


def test_rows_weights_and_task_scaling_in_step_take_the_compiled_path(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``step`` sends user rows, a weight and task scaling to ``step_general``: the same command
    as the general path (daqp solves the same QP: 1e-9 rad/s)."""
    robot = qpik.robots.paper_arm()
    ctrl, general = _pair(QPController, robot, ControllerConfig(), monkeypatch)
    q, v0, u = np.full(5, 0.3), np.zeros(5), np.array([0.01, 0.0, 0.01])
    for kwargs in [
        {"G": np.ones((1, 5)), "h": np.ones(1)},
        {"W": np.eye(3)},
        {"u_scalable": np.array([0.01, 0.0, 0.0])},
    ]:
        res = ctrl.step(q, v0, u, **kwargs)
        assert isinstance(res, hotpath.HotStepResult)
        np.testing.assert_allclose(res.v, general.step(q, v0, u, **kwargs).v, atol=DIRECT_TOL)
    assert isinstance(ctrl.step(q, v0, u), hotpath.HotStepResult)


def test_a_replaced_solver_or_limits_disable_the_hot_path() -> None:
    robot = qpik.robots.paper_arm()
    q, v0, u = np.full(5, 0.3), np.zeros(5), np.array([0.01, 0.0, 0.01])
    ctrl = QPController(robot, ControllerConfig())
    ctrl.solver = qpik.solvers.make_solver("daqp")  # e.g. a test's fault injection
    assert not isinstance(ctrl.step(q, v0, u), hotpath.HotStepResult)
    ctrl = QPController(robot, ControllerConfig())
    ctrl.limits = robot.limits.with_overrides(v_max=0.1)
    res = ctrl.step(q, v0, u)
    assert not isinstance(res, hotpath.HotStepResult) and np.all(np.abs(res.v) <= 0.1)


def test_solver_failure_falls_back_on_the_general_path_and_recovers() -> None:
    """``iter_limit = 2``: daqp fails whenever more than one bound must enter the working set."""
    robot = qpik.robots.paper_arm()
    ctrl = QPController(
        robot, ControllerConfig(nullspace_gain=50.0, solver_options={"iter_limit": 2})
    )
    assert ctrl.engine != "numpy"
    rng = np.random.default_rng(4)
    statuses = set()
    for q, v_prev, u, _a in _states(robot, rng, 40):
        res = ctrl.step(q, v_prev, u)
        statuses.add(res.status)
        assert np.all(np.isfinite(res.v)) and res.box.contains(res.v)
        if res.status is StepStatus.FALLBACK:
            assert "daqp" in res.message and not isinstance(res, hotpath.HotStepResult)
    assert StepStatus.FALLBACK in statuses  # the failure path was exercised
    # after failures the hot workspace was reset and solves again
    easy = ctrl.step(np.full(5, 0.3), np.zeros(5), np.array([1e-5, 0.0, 1e-5]), nullspace_gain=0.0)
    assert isinstance(easy, hotpath.HotStepResult) and easy.status is StepStatus.OPTIMAL


def test_results_are_independent_and_complete() -> None:
    robot = qpik.robots.paper_arm()
    ctrl = QPController(robot, ControllerConfig(nullspace_gain=50.0))
    q, v0 = np.full(5, 0.3), np.zeros(5)
    a = ctrl.step(q, v0, np.array([0.01, 0.0, 0.01]))
    v_a = a.v.copy()
    b = ctrl.step(q + 0.1, a.v, np.array([-0.02, 0.01, 0.0]))
    np.testing.assert_array_equal(a.v, v_a)  # the second step did not overwrite the first
    assert not np.shares_memory(a.v, b.v)
    for field in dataclasses.fields(qpik.StepResult):
        getattr(b, field.name)  # every field readable
    c = dataclasses.replace(b, message="copied")
    np.testing.assert_array_equal(c.box.lo, b.box.lo)
    assert c.message == "copied" and c.status is b.status


def test_hot_closed_loop_keeps_every_bound_with_jerk() -> None:
    """Recursive feasibility through the hot path (the suite's 10,000-step test covers daqp)."""
    robot = qpik.robots.panda()
    lim, dt = robot.limits, 1e-3
    ctrl = QPController(robot, ControllerConfig(nullspace_gain=0.0, dt=dt, use_jerk=True))
    rng = np.random.default_rng(9)
    q, v, a = random_q(robot, rng, margin=0.05), np.zeros(robot.n), np.zeros(robot.n)
    for k in range(1500):
        if k % 300 == 0:
            target = rng.normal(size=3) * 0.8  # [m], often unreachable
            z = rng.normal(size=robot.n) * 3.0  # pushing joints into their limits [rad/s]
        res = ctrl.step(q, v, 20.0 * (target - robot.position(q)), z, a_prev=a)
        assert isinstance(res, hotpath.HotStepResult)
        assert np.all(np.abs(res.v) <= lim.v_max * (1 + 1e-12))
        assert np.all(np.abs(res.v - v) <= lim.a_max * dt * (1 + 1e-9))
        a, v = (res.v - v) / dt, res.v
        q = q + v * dt
        assert np.all(q <= lim.q_max + 1e-12) and np.all(q >= lim.q_min - 1e-12), (k, q)


def test_without_numba_the_controllers_use_the_numpy_path(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(hotpath, "HAVE_NUMBA", False)
    robot = qpik.robots.paper_arm()
    assert QPController(robot, ControllerConfig()).engine == "numpy"
    assert DLSController(robot, ControllerConfig()).engine == "numpy"


def test_a_kernel_that_does_not_compile_turns_the_hot_path_off_with_a_warning(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(hotpath, "COMPILE_ERRORS", ["qp_build_kernel: TypingError: (simulated)"])
    monkeypatch.setattr(hotpath, "_warned", False)
    robot = qpik.robots.paper_arm()
    with pytest.warns(RuntimeWarning, match="hot path is off.*simulated"):
        ctrl = QPController(robot, ControllerConfig())
    assert ctrl.engine == "numpy"
    res = ctrl.step(np.full(5, 0.3), np.zeros(5), np.array([0.01, 0.0, 0.01]))
    assert not isinstance(res, hotpath.HotStepResult)  # the numpy path ran it
    assert res.status is not StepStatus.FALLBACK and res.box.contains(res.v)


# --------------------------------------------------------------- one source, run two ways
def _limit_rows(lim, dt):  # type: ignore[no-untyped-def]
    """The kernels' packed limits (6, n): q_min, q_max, v_max, a_max, j_max, pressed margin."""
    margin = np.minimum(lim.a_max * dt**2, qp_kernels.PRESSED_TOL)
    return np.array([lim.q_min, lim.q_max, lim.v_max, lim.a_max, lim.j_max, margin])


def test_the_box_is_one_source_compiled_and_on_arrays() -> None:
    """``qpik.bounds.joint_box`` (the element-wise source on numpy vectors) and the compiled
    kernel (the same source on scalars, joint by joint) and its plain-Python run: the same
    IEEE operations in the same order, so bit for bit (no fastmath)."""
    plain = step_kernels.plain_kernels()
    rng = np.random.default_rng(6)
    robot = qpik.robots.panda()
    lim, dt, n = robot.limits, 1e-3, robot.n
    packed = _limit_rows(lim, dt)
    for q, v_prev, _u, a_prev in _states(robot, rng, 16):
        for use_jerk in (False, True):
            want = joint_box(q, v_prev, dt, lim, a_prev, use_jerk)
            for kernel in (box.joint_box_kernel, plain.joint_box_kernel):
                lo, hi, ls, hs, rel = (np.empty(n) for _ in range(5))
                kernel(q, v_prev, a_prev, dt, use_jerk, packed, lo, hi, ls, hs, rel)
                np.testing.assert_array_equal(lo, want.lo)
                np.testing.assert_array_equal(hi, want.hi)
                np.testing.assert_array_equal(ls, want.lo_source)
                np.testing.assert_array_equal(hs, want.hi_source)
                np.testing.assert_array_equal(rel != 0, want.jerk_relaxed)


def test_braking_and_jerk_stop_are_one_source() -> None:
    """The braking distance, its inverse and the jerk stop: compiled on scalars and on numpy
    vectors (``qpik.bounds``), bit for bit, on random arguments spanning many ramp lengths."""
    rng = np.random.default_rng(3)
    v = np.abs(rng.normal(size=200)) * 2.0  # [rad/s]
    a = rng.normal(size=200) * 5.0  # [rad/s²]
    a_max, j_max, dt = np.full(200, 7.5), np.full(200, 400.0), 1e-3
    s = rng.uniform(0.0, 0.5, 200)  # [rad]
    dist, vel = bounds.braking_distance(v, a_max, dt), bounds.braking_velocity(s, a_max, dt)
    stop = bounds.jerk_stop_distance(v, a, a_max, j_max, dt)
    for i in range(200):
        assert box.braking_distance(v[i], a_max[i], dt) == dist[i]
        assert box.braking_velocity(s[i], a_max[i], dt) == vel[i]
        assert box.jerk_stop_distance(v[i], a[i], a_max[i], j_max[i], dt) == stop[i]
    assert (
        box.braking_velocity(np.inf, 7.5, dt) == np.inf == bounds.braking_velocity(np.inf, 7.5, dt)
    )


@pytest.mark.parametrize("m", [3, 6])
def test_the_qp_assembly_is_one_source(m: int) -> None:
    """The weighted QP (any ``m``, with ``W`` and task scaling): compiled and plain bit for bit,
    and equal to ``qpik.qp.weighted_qp``'s numpy/BLAS form to rounding (1e-14 relative: sums of
    ≤ 7 products in another order)."""
    plain = qp_kernels.plain_run()
    rng = np.random.default_rng(m)
    n, lam = 7, 0.01
    empty_box = qpik.JointBox.unbounded(n)
    for k in range(6):
        J = rng.normal(size=(m, n)) * 0.3
        u, us, z = rng.normal(size=m), rng.normal(size=m) * 0.1, rng.normal(size=n)
        a = rng.normal(size=(m, m))
        W = a @ a.T if k % 2 else None
        u_s = us if k % 3 == 2 else None
        P, c = qp_kernels.weighted_qp_matrices(J, u, z, lam, W=W, u_scalable=u_s)
        Wk = np.zeros((0, 0)) if W is None else W
        Pp, cp = np.empty_like(P), np.empty_like(c)
        plain.weighted_qp_kernel(
            J, u, z, lam, Wk, np.zeros(0) if u_s is None else u_s, 1e-5, Pp, cp
        )
        np.testing.assert_array_equal(P, Pp)
        np.testing.assert_array_equal(c, cp)
        if m == 3:  # qpik.qp takes a 3-row task
            ref = weighted_qp(J, u, z, lam, empty_box, W=W, u_scalable=u_s)
            scale = np.abs(ref.P).max()
            np.testing.assert_allclose(P, ref.P, rtol=0, atol=1e-14 * scale)
            np.testing.assert_allclose(c, ref.c, rtol=0, atol=1e-14 * np.abs(ref.c).max())


def test_the_progress_ratio_is_one_source() -> None:
    """Compiled and plain bit for bit; ``task_progress_ratio`` is the kernel; against numpy norms
    to 1e-12 (sums in another order)."""
    plain = qp_kernels.plain_run()
    rng = np.random.default_rng(7)
    robot = qpik.robots.panda()
    lim, dt = robot.limits, 1e-3
    packed = _limit_rows(lim, dt)
    for q, _v, u, _a in _states(robot, rng, 12):
        J = robot.jacobian(q)
        args = (np.ascontiguousarray(J), u, q, packed[0], packed[1], packed[5])
        got = qp_kernels.progress_ratio_kernel(*args)
        assert got == plain.progress_ratio_kernel(*args)
        assert got == task_progress_ratio(J, u, q, lim, dt)
        # numpy reference: ρ = ‖P Jᵀu‖ / (‖J‖_F ‖u‖), P zeroing the joints pressed outward
        g = J.T @ u
        margin = np.minimum(lim.a_max * dt * dt, qp_kernels.PRESSED_TOL)
        pressed = ((g > 0.0) & (q >= lim.q_max - margin)) | ((g < 0.0) & (q <= lim.q_min + margin))
        want = np.linalg.norm(np.where(pressed, 0.0, g)) / (np.linalg.norm(J) * np.linalg.norm(u))
        assert got == pytest.approx(want, rel=1e-12, abs=1e-15)


def test_the_step_tolerances_are_those_of_the_controller() -> None:
    for name in ("ACTIVE_TOL", "BOX_VIOLATION_TOL", "UNREACHABLE_RATIO", "PRESSED_TOL"):
        assert getattr(qp_kernels, name) == getattr(qpik.controller, name)


def test_plain_build_kernel_equals_the_compiled_one() -> None:
    plain = step_kernels.plain_kernels()
    robot = qpik.robots.paper_arm()
    hot = QPController(robot, ControllerConfig(nullspace_gain=50.0))._hot
    rng = np.random.default_rng(8)
    for q, v_prev, u, a_prev in _states(robot, rng, 4):
        outs = []
        for kernel in (step_kernels.qp_build_kernel, plain.qp_build_kernel):
            ws, out = hot.ws.copy(), np.zeros(hot.out_size)
            empty = step_kernels.EMPTY
            assert kernel(q, v_prev, u, empty, a_prev, 0.01, 50.0, ws, out) == step_kernels.OK
            outs.append((ws, out))
        np.testing.assert_array_equal(outs[0][1], outs[1][1])
        np.testing.assert_array_equal(outs[0][0], outs[1][0])


# --------------------------------------------------------------- the general QP forms
@pytest.mark.parametrize(
    ("arm", "route"), [("paper_arm", "fused"), ("panda", "fused"), ("panda", "model")]
)
def test_general_forms_equal_the_general_path(arm: str, route: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Task scaling, user rows and a task weight through ``step_general`` (daqp's C routines in
    the fused kernel, or ``daqp.Model`` through qpik.solvers) against the numpy path: the same
    QPs (assembled in another order) solved by daqp, so to 1e-9 rad/s (module doc); the scale
    ``s`` to 1e-7 (it multiplies a ~0.3 m/s command: 3e-8 m/s)."""
    robot = BUILTIN[arm]()
    n = robot.n
    if route == "model":
        monkeypatch.setattr(hotpath, "direct_verified", lambda: False)
    hot, general = _pair(QPController, robot, ControllerConfig(nullspace_gain=50.0), monkeypatch)
    if route == "fused" and hot.engine != "daqp-direct":
        pytest.skip("no direct daqp binding for this daqp release")
    rng = np.random.default_rng(21)
    compared, scaled = 0, 0
    for k, (q, v_prev, u, a_prev) in enumerate(_states(robot, rng, 48)):
        G = rng.normal(size=(4, n))
        kwargs = [
            {"u_scalable": rng.normal(size=3) * 0.3},
            {"G": G, "h": np.abs(G) @ np.full(n, 0.02)},  # feasible: |G v| <= h at |v| <= 0.02
            {"W": np.diag(rng.uniform(0.5, 2.0, 3))},
        ][k % 3]
        r_hot = hot._hot.step_general(q, v_prev, u, a_prev=a_prev, **kwargs)
        r_gen = general.step(q, v_prev, u, a_prev=a_prev, **kwargs)
        if r_gen.status is StepStatus.FALLBACK:
            assert r_hot is None  # the general path decides
            continue
        assert isinstance(r_hot, hotpath.HotStepResult), kwargs.keys()
        compared += 1
        scaled += r_gen.scale < 1.0
        np.testing.assert_allclose(r_hot.v, r_gen.v, rtol=0, atol=DIRECT_TOL)
        assert r_hot.status is r_gen.status and r_hot.scale == pytest.approx(r_gen.scale, abs=1e-7)
        assert r_hot.box.contains(r_hot.v)
        np.testing.assert_array_equal(r_hot.box.lo, r_gen.box.lo)
    assert compared >= 30 and scaled >= 3  # the scaled QP really ran


def test_pose_task_equals_the_numpy_reference() -> None:
    """The 6-row pose task (``J = [J_v; J_ω]``, ``J_ω`` the joint axes of the numpy forward
    kinematics) against ``qpik.qp.weighted_qp`` solved by daqp, on the Panda, to 1e-9 rad/s."""
    robot = qpik.robots.panda()
    n = robot.n
    ctrl = QPController(robot, ControllerConfig(nullspace_gain=0.0))
    solver = qpik.solvers.make_solver("daqp")
    rng = np.random.default_rng(22)
    for q, v_prev, _u, _a in _states(robot, rng, 12):
        u6 = rng.normal(size=6) * 0.2  # [m/s, rad/s]
        res = ctrl._hot.step_general(q, v_prev, u6)
        assert isinstance(res, hotpath.HotStepResult)
        axes, _points, _T = robot._frames(q)
        J6 = np.vstack([robot.jacobian(q), axes.T])
        box_ref = joint_box(q, v_prev, 1e-3, robot.limits)
        qp = weighted_qp(J6, u6, np.zeros(n), ctrl.config.damping, box_ref)
        ref = np.clip(solver.solve(qp).x, box_ref.lo, box_ref.hi)
        np.testing.assert_allclose(res.v, ref, rtol=0, atol=DIRECT_TOL)
        assert res.box.contains(res.v)


def test_general_forms_reject_what_the_general_path_must_judge() -> None:
    robot = qpik.robots.paper_arm()
    hot = QPController(robot, ControllerConfig())._hot
    q, v0, u = np.full(5, 0.3), np.zeros(5), np.array([0.01, 0.0, 0.01])
    assert hot.step_general(q, v0, u, W=-np.eye(3)) is None  # not PSD: the general path raises
    assert hot.step_general(q, v0, u, G=np.ones((1, 5))) is None  # G without h
    assert hot.step_general(q, v0, np.zeros(4)) is None  # neither a position nor a pose task
    assert hot.step_general(q, v0, u, u_scalable=np.full(3, np.nan)) is None
    assert isinstance(hot.step_general(q, v0, u, u_scalable=np.zeros(3)), hotpath.HotStepResult)


def test_strict_form_in_step_general_equals_the_general_path(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The strict cascade (qpik.hierarchy) compiled in ``step_general`` (daqp's C routines):
    the general path's command (daqp on both: 1e-9 rad/s); tests/test_strict_compiled.py
    compares them along closed loops."""
    robot = BUILTIN["paper_arm"]()
    hot, general = _pair(QPController, robot, ControllerConfig(priority="strict"), monkeypatch)
    if hot.engine != "daqp-direct":
        pytest.skip("no direct daqp binding for this daqp release")
    q, v_prev, u = np.full(robot.n, 0.3), np.zeros(robot.n), np.array([0.01, 0.0, 0.0])
    res = hot._hot.step_general(q, v_prev, u)
    assert isinstance(res, hotpath.HotStepResult)
    np.testing.assert_allclose(res.v, general.step(q, v_prev, u).v, rtol=0, atol=DIRECT_TOL)


def test_levels_solved_is_the_general_paths() -> None:
    """The ``u`` form is one level: a solved QP step reports ``levels_solved = 1`` on both
    paths, weighted or strict, every form; the closed form solves no QP level (0)."""
    robot = BUILTIN["paper_arm"]()
    q, v0, u = np.full(5, 0.3), np.zeros(5), np.array([0.01, 0.0, 0.01])
    forms = [{}, {"u_scalable": np.array([0.02, 0.0, 0.0])}, {"W": np.eye(3)}]
    forms.append({"G": np.ones((1, 5)), "h": np.ones(1)})
    for priority in ("weighted", "strict"):
        cfg = ControllerConfig(priority=priority)
        ctrl = QPController(robot, cfg)
        with general_path():
            general = QPController(robot, cfg)
        for kwargs in forms:
            r_hot, r_gen = ctrl.step(q, v0, u, **kwargs), general.step(q, v0, u, **kwargs)
            assert r_gen.levels_solved == 1 and r_gen.status is not StepStatus.FALLBACK
            if ctrl.engine == "daqp-direct" or priority == "weighted":
                assert isinstance(r_hot, hotpath.HotStepResult), (priority, kwargs)
            assert r_hot.levels_solved == 1, (priority, kwargs)
    dls = DLSController(robot, ControllerConfig())
    assert isinstance(dls.step(q, v0, u), hotpath.HotStepResult)
    assert dls.step(q, v0, u).levels_solved == 0


def test_a_twist_through_step_takes_the_compiled_path(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``step(q, v_prev, u)`` with a (6,) twist runs the compiled pose step, the general path's
    command to 1e-9 rad/s (module doc)."""
    robot = qpik.robots.panda()
    ctrl, general = _pair(QPController, robot, ControllerConfig(), monkeypatch)
    rng = np.random.default_rng(23)
    for q, v_prev, _u, _a in _states(robot, rng, 8):
        u6 = rng.normal(size=6) * 0.2  # [m/s, rad/s]
        res = ctrl.step(q, v_prev, u6)
        assert isinstance(res, hotpath.HotStepResult)
        np.testing.assert_allclose(res.v, general.step(q, v_prev, u6).v, rtol=0, atol=DIRECT_TOL)


def test_a_weight_changed_in_place_is_checked_again(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The compiled step keeps the last weight that passed its check; the same array with
    other entries is checked again (not PSD: the general path raises) and then used (the
    general path's command to 1e-9 rad/s, module doc, and not the old weight's)."""
    robot = qpik.robots.paper_arm()
    ctrl, general = _pair(QPController, robot, ControllerConfig(dt=0.01), monkeypatch)
    q, v0, u = np.full(5, 0.3), np.zeros(5), np.array([0.01, 0.0, 0.01])
    W = np.eye(3)
    first = ctrl.step(q, v0, u, W=W)
    assert isinstance(first, hotpath.HotStepResult)
    W[0, 0] = -1.0
    assert ctrl._hot.step_general(q, v0, u, W=W) is None
    with pytest.raises(qpik.errors.InvalidInputError, match="W must be symmetric"):
        ctrl.step(q, v0, u, W=W)
    W[0, 0] = 2.0  # PSD again
    res = ctrl.step(q, v0, u, W=W)
    assert isinstance(res, hotpath.HotStepResult)
    np.testing.assert_allclose(res.v, general.step(q, v0, u, W=W).v, rtol=0, atol=DIRECT_TOL)
    assert np.max(np.abs(res.v - first.v)) > 1e-3  # [rad/s] the new weight moved the command


def test_strided_rows_are_read_as_their_contiguous_copy() -> None:
    """A strided ``G`` (a column slice) and ``u_scalable`` give the step of their contiguous
    copies, bit for bit (the same kernel on the same values, from the same cold start)."""
    robot = qpik.robots.paper_arm()
    ctrl, other = QPController(robot, ControllerConfig()), QPController(robot, ControllerConfig())
    q, v0, u = np.full(5, 0.3), np.zeros(5), np.array([0.01, 0.0, 0.01])
    wide = np.ones((2, 10))
    wide[1] = -1.0
    G, h = wide[:, ::2], np.full(2, 0.01)
    u_s = np.array([0.02, 0.0, 0.0, 0.0, 0.01, 0.0])[::2]
    assert not G.flags.c_contiguous and not u_s.flags.c_contiguous
    res = ctrl.step(q, v0, u, G=G, h=h, u_scalable=u_s)
    ref = other.step(q, v0, u, G=G.copy(), h=h, u_scalable=u_s.copy())
    assert isinstance(res, hotpath.HotStepResult) and isinstance(ref, hotpath.HotStepResult)
    np.testing.assert_array_equal(res.v, ref.v)
    assert res.scale == ref.scale
