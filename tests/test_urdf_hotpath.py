"""The compiled hot path on URDF chains (qpik.robots.TreeChain) against the general numpy path.

Robots: the 7-DOF example arm, the Panda from example-robot-data's URDF (tip ``panda_hand``)
and a small chain with a prismatic joint (its angular Jacobian column is 0, not its axis).

Tolerances. The hot path runs the tree's forward pass (qpik.compiled.tree_kernels, the robot's own
kernel) and ∇w by pivoted Gram–Schmidt (error ~ε·cond(J)), the general path ∇w by the trace
form (~ε·cond(J)²), and both form the same QP in another order: as in tests/test_hotpath.py,
with λ ≥ 1e-3 m and ‖J‖ ≲ 1 m, cond(P) ≤ 1e6 and |v| ≲ 10 rad/s, so the direct solvers (daqp,
the closed form) agree to 1e6 · 1e-16 · 10 = 1e-9 rad/s; proxqp and osqp to docs/design.md
§4's 1e-6 rad/s. The joint box is one source: equal bit for bit.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from conftest import central_difference, panda_urdf, random_q

import qpik
from qpik import ControllerConfig, DLSController, QPController, StepStatus, hotpath
from qpik.compiled import chain_arrays, kinematics, step_kernels
from qpik.limits import LinearLimit
from qpik.robots import example_arm7, from_urdf, from_urdf_string, manipulability_gradient_from
from qpik.tasks import ManipulabilityTask, PoseTask
from qpik.tasks.pose import pose_error
from qpik.testing import general_path

pytestmark = pytest.mark.skipif(
    not hotpath.HAVE_NUMBA, reason="the hot path needs numba (qpik[fast]); general path only"
)

DIRECT_TOL = 1e-9  # [rad/s] daqp and the closed form (module doc)
ITERATIVE_TOL = 1e-6  # [rad/s] proxqp, osqp (docs/design.md §4)
FAST = [s for s in hotpath.FAST_SOLVERS if s in qpik.available_solvers()]
DT = 1e-3  # [s]
GAIN = 5.0  # [1/s], position and pose tasks

_LIM = 'lower="-2.0" upper="2.0" velocity="1.5" effort="10"'
_SLIDE = 'lower="-0.1" upper="0.3" velocity="0.5" effort="10"'
PRISMATIC_URDF = (
    '<robot name="rprrr">'
    + "".join(f'<link name="l{i}"/>' for i in range(7))
    + "".join(
        f'<joint name="{name}" type="{kind}"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/><limit {lim}/></joint>'
        for i, (name, kind, xyz, rpy, axis, lim) in enumerate(
            [
                ("j1", "revolute", "0 0 0.2", "0 0 0", "0 0 1", _LIM),
                ("slide", "prismatic", "0.1 0 0.1", "0.3 0 0", "1 0 0", _SLIDE),
                ("j3", "revolute", "0 0.05 0.2", "0 0.4 0", "0 1 0", _LIM),
                ("j4", "revolute", "0.2 0 0", "0.2 0 -0.3", "0.6 0 0.8", _LIM),
                ("j5", "revolute", "0 0 0.15", "0 0 0", "1 0 0", _LIM),
            ]
        )
    )
    + '<joint name="tool" type="fixed"><parent link="l5"/><child link="l6"/>'
    '<origin xyz="0.02 0 0.1" rpy="0.5 -0.4 1.2"/></joint></robot>'
)


@functools.cache
def robot_named(name: str):  # type: ignore[no-untyped-def]
    """The test robots (module doc), built once."""
    if name == "example_arm7":
        return example_arm7()
    if name == "panda_urdf":
        return from_urdf(panda_urdf(), "panda_hand", a_max=10.0, j_max=1000.0)
    return from_urdf_string(PRISMATIC_URDF, "l6", a_max=5.0, j_max=500.0)


ROBOTS = ("example_arm7", "panda_urdf", "prismatic")


def _pair(cls, robot, cfg, monkeypatch):  # type: ignore[no-untyped-def]
    """The same controller twice: with the hot path, and forced onto the general path."""
    hot = cls(robot, cfg)
    with general_path():
        general = cls(robot, cfg)
    assert hot.engine != "numpy" and general.engine == "numpy"
    return hot, general


def closed_loop_states(robot, rng, episodes=8, steps=24):  # type: ignore[no-untyped-def]
    """States ``(q, v_prev, u, a_prev)`` of short closed loops of the general-path controller
    (``u = K (x* − x)``), two kinds of episode in turn:

    * hard: one joint within 0.02 of a position limit, moving fast, a target 0.3 m away (a few
      m/s: the velocity and acceleration bounds bind on every joint) and a null-space push
      ``z`` into the limits;
    * gentle: toward a target 1 cm away, already moving at the task's minimum-norm velocity,
      a small ``z``: the command stays inside the box, some joints at a bound, some free.
    """
    lim, n = robot.limits, robot.n
    cfg = ControllerConfig(nullspace_gain=0.0, dt=DT)
    with general_path():
        ctrl = QPController(robot, cfg)
    states = []
    for episode in range(episodes):
        hard = episode % 2 == 0
        q = random_q(robot, rng, margin=0.05)
        if hard:
            j = rng.integers(n)
            edge = lim.q_max[j] if rng.random() < 0.5 else lim.q_min[j]
            q[j] = edge + rng.uniform(-0.02, 0.02)
        reach = 0.3 if hard else 0.01  # [m]
        target = robot.position(q) + rng.normal(size=3) * reach / np.sqrt(3.0)
        if hard:
            v = rng.uniform(-0.8, 0.8, n) * lim.v_max
        else:  # already moving at the task's minimum-norm velocity
            v = np.linalg.pinv(robot.jacobian(q)) @ (GAIN * (target - robot.position(q)))
        a = np.zeros(n)
        z = rng.normal(size=n) * (2.0 if hard else 0.02)  # [rad/s]
        for _k in range(steps):
            u = GAIN * (target - robot.position(q))
            states.append((q.copy(), v.copy(), u, a.copy()))
            res = ctrl.step(q, v, u, z, a_prev=a)
            a, v = (res.v - v) / DT, res.v
            q = q + v * DT
    return states


@functools.cache
def states_of(name: str) -> tuple:
    """:func:`closed_loop_states` of a test robot, seeded per robot, computed once."""
    return tuple(closed_loop_states(robot_named(name), np.random.default_rng(ROBOTS.index(name))))


# ------------------------------------------------------------------------ the kinematics
@pytest.mark.parametrize("name", ROBOTS)
def test_compiled_tree_kinematics_are_the_robots(name: str) -> None:
    """The hot path's kinematics (:func:`qpik.compiled.kinematics.tree_kinematics`): compiled
    and plain Python bit for bit; ``x``, ``R``, ``J_v`` and ``J_ω`` bit for bit the robot's
    (the same pose_jacobian kernel); ``w`` and ``∇w`` equal to the numpy ``sqrt(det(J Jᵀ))`` and
    trace/SVD form (:func:`qpik.robots.manipulability_gradient_from`) to 1e-12 relative (two
    roundings of ~n² products, κ of a few hundred: ~1e-13)."""
    robot = robot_named(name)
    n = robot.n
    params = chain_arrays.TreeArrays.from_chain(robot).packed()
    plain = kinematics.plain_kernels()
    rng = np.random.default_rng(30 + ROBOTS.index(name))
    for _ in range(10):
        q = random_q(robot, rng)
        buf, buf_plain = (np.zeros(kinematics.buffer_size.py_func(n)) for _ in range(2))
        p_plain = params.copy()
        w = kinematics.tree_kinematics(q, params, buf)
        assert plain.tree_kinematics(q, p_plain, buf_plain) == w
        np.testing.assert_array_equal(buf_plain, buf)
        x, J, grad, axes, _points, _basis = kinematics.unpack_buffer.py_func(buf, n)
        R = kinematics.unpack_rotation.py_func(buf, n)
        T, J6 = robot.pose_and_jacobian(q)
        np.testing.assert_array_equal(x, T[:3, 3])
        np.testing.assert_array_equal(R, T[:3, :3])
        np.testing.assert_array_equal(J, J6[:3])
        np.testing.assert_array_equal(axes, J6[3:].T)
        assert w == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)), rel=1e-12)
        want = manipulability_gradient_from(J6[:3], robot.hessian(q))  # the numpy trace form
        np.testing.assert_allclose(grad, want, rtol=0, atol=1e-12 * np.abs(want).max())
    assert np.isnan(kinematics.tree_kinematics(np.full(n, np.nan), params, buf))
    assert np.isnan(kinematics.tree_kinematics(np.zeros(n + 1), params, buf))


def test_compiled_tree_gradient_matches_central_differences() -> None:
    """∇w of the kernel against central differences of the robot's ``w`` (h = 1e-5: error
    ~h²|w'''| + ε|w|/h ≈ 1e-11 for these sub-metre chains; 1e-8 m³/rad catches a wrong term),
    on the chain with a prismatic joint, whose Hessian terms have ``J_ω = 0``."""
    robot = robot_named("prismatic")
    params = chain_arrays.TreeArrays.from_chain(robot).packed()
    buf = np.zeros(kinematics.buffer_size.py_func(robot.n))
    rng = np.random.default_rng(33)
    for _ in range(5):
        q = random_q(robot, rng, margin=0.01)
        kinematics.tree_kinematics(q, params, buf)
        grad = kinematics.unpack_buffer.py_func(buf, robot.n)[2]
        fd = central_difference(robot.manipulability, q, 1e-5)
        np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-8)


def test_panda_kinematics_match_pinocchio() -> None:
    """The hot path's pose and world Jacobian of the Panda URDF against pinocchio on the same
    file (LOCAL_WORLD_ALIGNED, frame ``panda_hand``): two double-precision evaluations of ≤ 10
    rigid transforms of a ~1 m arm, ~1e-15; 1e-12 [m, 1, m/rad]."""
    pin = pytest.importorskip("pinocchio")
    robot = robot_named("panda_urdf")
    model = pin.buildModelFromUrdf(str(panda_urdf()))  # and the two finger joints
    data = model.createData()
    fid = model.getFrameId("panda_hand")
    idx = [model.joints[model.getJointId(j)].idx_q for j in robot.joint_names]
    params = chain_arrays.TreeArrays.from_chain(robot).packed()
    buf = np.zeros(kinematics.buffer_size.py_func(robot.n))
    rng = np.random.default_rng(34)
    for _ in range(10):
        q = random_q(robot, rng)
        kinematics.tree_kinematics(q, params, buf)
        x, J, _grad, axes, _p, _b = kinematics.unpack_buffer.py_func(buf, robot.n)
        R = kinematics.unpack_rotation.py_func(buf, robot.n)
        qp = pin.neutral(model)
        qp[idx] = q
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        jac = pin.computeFrameJacobian(model, data, qp, fid, pin.LOCAL_WORLD_ALIGNED)[:, idx]
        np.testing.assert_allclose(x, data.oMf[fid].translation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(R, data.oMf[fid].rotation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.vstack([J, axes.T]), jac, rtol=0, atol=1e-12)


# ------------------------------------------------------------------------ the plain step
@pytest.mark.parametrize("solver", FAST)
@pytest.mark.parametrize("name", ROBOTS)
def test_hot_qp_step_equals_the_general_path(solver: str, name: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``QPController.step(q, v_prev, u)`` with ``z = k ∇w`` (in the kernel) or a given ``z``,
    the jerk bound on and off, per-step damping: the hot path against the general path."""
    robot = robot_named(name)
    rng = np.random.default_rng(40 + ROBOTS.index(name))
    tol = DIRECT_TOL if solver == "daqp" else ITERATIVE_TOL
    n_checked = n_active = n_free = 0
    for use_jerk, k_null in ((False, 0.0), (True, 50.0)):  # k_null: ∇w in the kernel [rad/s/m³]
        cfg = ControllerConfig(
            solver=solver, nullspace_gain=k_null, damping=0.01, dt=DT, use_jerk=use_jerk
        )
        hot, general = _pair(QPController, robot, cfg, monkeypatch)
        for k, (q, v_prev, u, a_prev) in enumerate(states_of(name)[::3]):
            kwargs = {"a_prev": a_prev} if k % 2 else {}
            if k % 3 == 0:
                kwargs["damping"] = 0.02  # [m]
            z = rng.normal(size=robot.n) * 0.1 if k % 5 == 0 else None  # [rad/s]
            r_hot = hot.step(q, v_prev, u, z, **kwargs)
            r_gen = general.step(q, v_prev, u, z, **kwargs)
            assert isinstance(r_hot, hotpath.HotStepResult)  # the compiled path answered
            np.testing.assert_array_equal(r_hot.box.lo, r_gen.box.lo)
            np.testing.assert_array_equal(r_hot.box.hi, r_gen.box.hi)
            assert r_hot.box.contains(r_hot.v) and np.all(np.isfinite(r_hot.v))
            if r_gen.status is StepStatus.FALLBACK:  # the general solver failed, hot did not
                continue
            n_checked += 1
            n_active += bool(r_gen.active.any())
            n_free += int(np.sum(~r_gen.active))
            np.testing.assert_allclose(r_hot.v, r_gen.v, rtol=0, atol=tol)
            assert r_hot.status is r_gen.status, (k, r_hot.status, r_gen.status)
            np.testing.assert_array_equal(r_hot.active, r_gen.active)
            np.testing.assert_array_equal(r_hot.x, r_gen.x)  # the same forward pass [m]
            assert r_hot.w == pytest.approx(r_gen.w, rel=1e-12, abs=1e-18)  # [m³]
    assert n_checked >= 100 and n_active >= 60  # bound-active states really were compared
    assert n_free >= 100  # and joints off their bounds, where the QP's optimum decides


@pytest.mark.parametrize("name", ROBOTS)
def test_hot_dls_step_equals_the_general_path(name: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    robot = robot_named(name)
    rng = np.random.default_rng(50 + ROBOTS.index(name))
    cfg = ControllerConfig(damping=0.01, nullspace_gain=50.0, dt=DT)
    hot, general = _pair(DLSController, robot, cfg, monkeypatch)
    for k, (q, v_prev, u, _a) in enumerate(states_of(name)[::4]):
        z = rng.normal(size=robot.n) * 0.1 if k % 3 == 0 else None
        r_hot, r_gen = hot.step(q, v_prev, u, z), general.step(q, v_prev, u, z)
        assert isinstance(r_hot, hotpath.HotStepResult)
        np.testing.assert_allclose(r_hot.v, r_gen.v, rtol=0, atol=DIRECT_TOL)
        assert r_hot.status is r_gen.status and r_hot.unreachable is r_gen.unreachable


def test_plain_build_kernel_equals_the_compiled_one_on_a_tree() -> None:
    """The build kernel over a URDF workspace, compiled and as plain Python: bit for bit."""
    robot = robot_named("prismatic")
    plain = step_kernels.plain_kernels()
    hot = QPController(robot, ControllerConfig(nullspace_gain=50.0))._hot
    for q, v_prev, u, a_prev in states_of("prismatic")[::20]:
        outs = []
        for kernel in (step_kernels.qp_build_kernel, plain.qp_build_kernel):
            ws, out = hot.ws.copy(), np.zeros(hot.out_size)
            empty = step_kernels.EMPTY
            assert kernel(q, v_prev, u, empty, a_prev, 0.01, 50.0, ws, out) == step_kernels.OK
            outs.append((ws, out))
        np.testing.assert_array_equal(outs[0][1], outs[1][1])
        np.testing.assert_array_equal(outs[0][0], outs[1][0])


# ------------------------------------------------------------------------ the general forms
def _feasible_rows(ctrl, G, q, v_prev, a_prev):  # type: ignore[no-untyped-def]
    """``h`` with ``G v ≤ h`` for every ``v`` within 0.02 rad/s of the box's centre (inside the
    box), active at about half of the solutions."""
    box = ctrl.box(q, v_prev, a_prev)
    return G @ (0.5 * (box.lo + box.hi)) + np.abs(G) @ np.full(G.shape[1], 0.02)


@pytest.mark.parametrize("name", ROBOTS)
def test_rows_weight_and_scaling_equal_the_general_path(name: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``step`` with user rows, a task weight or task scaling (``step_general``, compiled)
    against the general path: daqp on the same QPs, 1e-9 rad/s; the scale ``s`` to 1e-7 (it
    multiplies a feed-forward of ~1 m/s)."""
    robot = robot_named(name)
    n = robot.n
    cfg = ControllerConfig(nullspace_gain=50.0, dt=DT)
    hot, general = _pair(QPController, robot, cfg, monkeypatch)
    rng = np.random.default_rng(60 + ROBOTS.index(name))
    compared = scaled = 0
    for k, (q, v_prev, u, a_prev) in enumerate(states_of(name)[::2]):
        G = rng.normal(size=(4, n))
        kwargs = [
            {"u_scalable": rng.normal(size=3) * 0.5},  # [m/s]
            {"G": G, "h": _feasible_rows(general, G, q, v_prev, a_prev)},
            {"W": np.diag(rng.uniform(0.5, 2.0, 3))},
        ][k % 3]
        r_hot = hot.step(q, v_prev, u, a_prev=a_prev, **kwargs)
        r_gen = general.step(q, v_prev, u, a_prev=a_prev, **kwargs)
        if r_gen.status is StepStatus.FALLBACK:
            continue
        assert isinstance(r_hot, hotpath.HotStepResult), kwargs.keys()
        compared += 1
        scaled += r_gen.scale < 1.0
        np.testing.assert_allclose(r_hot.v, r_gen.v, rtol=0, atol=DIRECT_TOL)
        assert r_hot.status is r_gen.status
        assert r_hot.scale == pytest.approx(r_gen.scale, abs=1e-7)
        assert r_hot.box.contains(r_hot.v)
    assert compared >= 60 and scaled >= 5  # the scaled QP really ran


def _pose_target(robot, q, rng):  # type: ignore[no-untyped-def]
    """The tip pose at ``q`` moved by ~5 cm and turned by ~0.1 rad per axis."""
    from scipy.spatial.transform import Rotation

    T = robot.pose(q)
    T[:3, 3] += rng.normal(size=3) * 0.05  # [m]
    T[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) * 0.1).as_matrix() @ T[:3, :3]
    return T


@pytest.mark.parametrize("name", ROBOTS)
def test_pose_forms_equal_the_general_tasks_path(name: str, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The 6-row pose task through ``step_general`` (``J = [J_v; J_ω]`` from the compiled
    state) against the general path's ``tasks=[PoseTask, ManipulabilityTask]``: alone, with
    a weight, with user rows ``G v ≤ h`` (``LinearLimit``), with task scaling (the task's
    ``scalable`` twist); daqp, 1e-9 rad/s, ``s`` to 1e-7."""
    robot = robot_named(name)
    n, k_null = robot.n, 5.0
    cfg = ControllerConfig(nullspace_gain=k_null, dt=DT)
    hot, general = _pair(QPController, robot, cfg, monkeypatch)
    rng = np.random.default_rng(70 + ROBOTS.index(name))
    compared = scaled = 0
    for k, (q, v_prev, _u, a_prev) in enumerate(states_of(name)[::3]):
        target = _pose_target(robot, q, rng)
        u6 = GAIN * pose_error(target, robot.pose(q))  # [m/s, rad/s]
        task: dict = {"gain": GAIN}
        fast: dict = {}
        limits = []
        kind = k % 4
        if kind == 1:
            pw, ow = rng.uniform(0.5, 2.0, 2)
            task |= {"position_weight": pw, "orientation_weight": ow}
            fast["W"] = np.diag([pw] * 3 + [ow] * 3)
        elif kind == 2:
            G = rng.normal(size=(3, n))
            h = _feasible_rows(general, G, q, v_prev, a_prev)
            limits = [LinearLimit(G, h)]
            fast |= {"G": G, "h": h}
        elif kind == 3:
            us = rng.normal(size=6) * 0.5  # [m/s, rad/s]
            task["scalable"] = us
            fast["u_scalable"] = us
        tasks = [PoseTask(target, **task), ManipulabilityTask(gain=k_null)]
        r_gen = general.step(q, v_prev, tasks=tasks, limits=limits, a_prev=a_prev)
        r_hot = hot._hot.step_general(q, v_prev, u6, a_prev=a_prev, **fast)
        if r_gen.status is StepStatus.FALLBACK:
            continue
        assert isinstance(r_hot, hotpath.HotStepResult)
        compared += 1
        scaled += r_gen.scale < 1.0
        np.testing.assert_allclose(r_hot.v, r_gen.v, rtol=0, atol=DIRECT_TOL)
        assert r_hot.status is r_gen.status
        assert r_hot.scale == pytest.approx(r_gen.scale, abs=1e-7)
        assert r_hot.box.contains(r_hot.v)
    assert compared >= 40 and scaled >= 2
