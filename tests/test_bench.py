"""``qpik bench`` smoke test (no timing asserts) and the peers' models against our kinematics."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import random_q

from qpik.cli import main
from qpik.robots import BUILTIN

ARMS = ("paper_arm", "panda")


def test_bench_quick_runs_and_writes_its_files(tmp_path, capsys, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from experiments import bench_step

    drawn = []  # every pose_targets call: the qpik pose case's, then the peers'
    original = bench_step.pose_targets

    def recorded(*args):  # type: ignore[no-untyped-def]
        drawn.append(original(*args))
        return drawn[-1]

    monkeypatch.setattr(bench_step, "pose_targets", recorded)
    assert main(["bench", "--quick", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "bench_step.json").read_text())
    table = (tmp_path / "bench_step.md").read_text()
    assert {"machine", "steps", "procedures", "settings"} <= set(data)
    assert "paper_arm/dls" in data["steps"] and "panda/qp daqp fast" in data["steps"]
    assert "| arm | case | median |" in table and table in capsys.readouterr().out
    assert data["steps"]["paper_arm/dls"]["first_call_median_us"] > 0
    assert {"pose, numpy"} <= set(data["procedures"]["panda"]["batch"])
    # the tasks-form cases and the peers' pose + posture cases run on the pose targets of
    # qpik's pose case
    # qpik's pose case, the tasks form's and the peers' (same draw), then the URDF's pose case
    # and its tasks form (same draw)
    assert len(drawn) == 5
    for k in (1, 2):
        np.testing.assert_array_equal(np.array(drawn[0][0]), np.array(drawn[k][0]))
    np.testing.assert_array_equal(np.array(drawn[3][0]), np.array(drawn[4][0]))
    for arm in ("panda", "panda_urdf"):
        assert f"{arm}/qp daqp tasks PoseTask + PostureTask, strict, set_target" in data["steps"]
    assert "The tasks form against its targets" in table
    # the collision case beside mink's (experiments/bench_collision.py)
    assert "panda_urdf/qp pose + posture + 20 capsule pairs" in data["steps"]
    assert any("CollisionAvoidanceLimit (20 pairs)" in key for key in data["steps"])
    assert "panda_urdf/qp pose > posture (u form) + 20 capsule pairs" in data["steps"]
    assert any("CollisionAvoidanceLimit alone" in key for key in data["steps"])


def test_bench_rejects_a_bad_step_count(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["bench", "--steps", "0", "--out", str(tmp_path / "x")]) == 2
    assert "steps must be an integer >= 1, got 0" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # rejected before any work


@pytest.mark.parametrize("arm", ARMS)
def test_mink_model_agrees_with_our_kinematics(arm: str) -> None:
    pytest.importorskip("mink")
    import mujoco

    from experiments.bench_step import mink_setup

    robot = BUILTIN[arm]()
    _mink, configuration, _task, _limits = mink_setup(robot)
    model, data = configuration.model, configuration.data
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
    jac = np.zeros((3, model.nv))
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = random_q(robot, rng)
        configuration.update(q)
        mujoco.mj_jacSite(model, data, jac, None, site)
        x, J = robot.position_and_jacobian(q)
        # the MJCF's 17-digit poses reproduce the chain to rounding: 1e-12 m is ~1000 ε·reach
        np.testing.assert_allclose(data.site_xpos[site], x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(jac, J, rtol=0, atol=1e-12)  # [m/rad]


@pytest.mark.parametrize("arm", ARMS)
def test_pink_model_agrees_with_our_kinematics(arm: str) -> None:
    pytest.importorskip("pink")
    import pinocchio as pin

    from experiments.bench_step import pink_model

    robot = BUILTIN[arm]()
    model = pink_model(robot)
    data = model.createData()
    frame = model.getFrameId("ee")
    np.testing.assert_array_equal(model.velocityLimit, robot.limits.v_max)
    np.testing.assert_allclose(model.lowerPositionLimit, robot.limits.q_min, rtol=0, atol=1e-15)
    np.testing.assert_allclose(model.upperPositionLimit, robot.limits.q_max, rtol=0, atol=1e-15)
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = random_q(robot, rng)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J6 = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        x, J = robot.position_and_jacobian(q)
        np.testing.assert_allclose(data.oMf[frame].translation, x, rtol=0, atol=1e-12)  # [m]
        np.testing.assert_allclose(J6[:3], J, rtol=0, atol=1e-12)  # [m/rad]


@pytest.mark.parametrize("peer", ["mink", "pink"])
def test_peers_solve_the_same_position_task(peer: str) -> None:
    """Inside the limits and slow, each peer's step achieves the commanded ``u = K (x_t − x)``
    (targets carry the current orientation, as in the benchmark: see ``target_rotations``)."""
    pytest.importorskip(peer)
    from experiments import bench_step as b

    robot = BUILTIN["paper_arm"]()
    q = b.home(robot)
    x = robot.position(q)
    target = x + np.array([1e-4, -2e-4, 1e-4])  # [m]: u = K · 0.24 mm, far from v_max
    if peer == "mink":
        mink, configuration, task, limits = b.mink_setup(robot)
        configuration.update(q)
        rot = mink.SO3.from_matrix(robot.transform(q)[:3, :3])  # the task is position only
        task.set_target(mink.SE3.from_rotation_and_translation(rot, target))
        v = mink.solve_ik(configuration, [task], b.DT, "daqp", damping=1e-12, limits=limits)
    else:
        import pinocchio as pin

        pink, configuration, task, limits = b.pink_setup(robot, q)
        task.set_target(pin.SE3(robot.transform(q)[:3, :3], target))
        v = pink.solve_ik(configuration, [task], b.DT, "daqp", damping=1e-12, limits=limits)
    u = b.GAIN * (target - x)  # [m/s]
    # The peers' error is the SE(3) log of the pose error, whose Jacobian couples the 0.24 mm
    # position error with the angular velocity: a relative deviation ~ ‖e‖ / link length
    # (2.4e-4 m / 0.025 m ≈ 1e-2 at most; measured ~1e-3). Their 1e-12 damping adds ~1e-9.
    np.testing.assert_allclose(robot.jacobian(q) @ v, u, rtol=1e-2, atol=1e-12)
    assert np.all(np.abs(v) <= robot.limits.v_max)


def test_mink_and_the_compiled_pose_step_solve_the_same_pose_task() -> None:
    """Inside the limits and slow, mink's ``FrameTask`` (position and orientation) and qpik's
    6-row pose step both achieve the commanded twist ``u = K [x* − x; rotvec(R* Rᵀ)]``: the
    peer's SE(3) log differs from this error at second order (relative ~ ‖e‖ = 1e-4 here),
    qpik's damping λ = 1e-6 m adds ~λ²/σ_min² ≈ 1e-8; tolerance 1e-2 of ‖u‖."""
    pytest.importorskip("mink")
    from scipy.spatial.transform import Rotation

    from experiments import bench_step as b
    from qpik import ControllerConfig, QPController

    robot = BUILTIN["panda"]()
    q = b.home(robot)
    T = robot.transform(q)
    target_x = T[:3, 3] + np.array([1e-4, -1e-4, 5e-5])  # [m]
    target_r = T[:3, :3] @ Rotation.from_rotvec([1e-4, 5e-5, -1e-4]).as_matrix()
    turn = Rotation.from_matrix(target_r @ T[:3, :3].T).as_rotvec()
    u6 = b.GAIN * np.concatenate([target_x - T[:3, 3], turn])
    axes, _points, _T = robot._frames(q)
    J6 = np.vstack([robot.jacobian(q), axes.T])  # world frame, numpy forward kinematics
    ctrl = QPController(robot, ControllerConfig(nullspace_gain=0.0))
    if ctrl.engine == "numpy":
        pytest.skip("no compiled hot path (numba not installed)")
    ours = ctrl._hot.step_general(q, np.zeros(robot.n), u6, damping=1e-6)
    mink, configuration, _task, limits = b.mink_setup(robot)
    task = mink.FrameTask("ee", "site", position_cost=1.0, orientation_cost=1.0, gain=b.GAIN * b.DT)
    configuration.update(q)
    task.set_target(
        mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target_r), target_x)
    )
    theirs = mink.solve_ik(configuration, [task], b.DT, "daqp", damping=1e-12, limits=limits)
    for v in (ours.v, theirs):
        assert np.linalg.norm(J6 @ v - u6) <= 1e-2 * np.linalg.norm(u6)


def _pose_posture_peers(robot, q_ref):  # type: ignore[no-untyped-def]
    pytest.importorskip("mink")
    pytest.importorskip("pink")
    from experiments import bench_step as b

    return b.mink_pose_posture(robot, q_ref), b.pink_pose_posture(robot, q_ref)


def test_mink_and_pink_agree_on_the_pose_posture_step() -> None:
    """mink and pink, given the same ``FrameTask`` + ``PostureTask`` QP (same costs, gains,
    limits, damping, on models that match ours to 1e-12), return the same velocity. Their
    inputs agree to rounding; the QP's Hessian ``H = JᵀJ + c_p² I`` has ``κ(H) ≈ σ₁²/c_p² ≈ 4e6``
    (the posture cost alone fixes the null-space component), so the answers may differ by
    ~ε κ(H) relative: tolerance ``10 ε κ(H)`` (≈ 9e-9). States: closed-loop benchmark states
    (the velocity or position limit active on most) and slow ones inside the limits."""
    from experiments import bench_step as b

    robot = BUILTIN["panda"]()
    rng = np.random.default_rng(31)
    states = b.closed_loop_states(robot, 600, rng)
    rotations, _U6 = b.pose_targets(robot, states, rng)
    mink_peer, pink_peer = _pose_posture_peers(robot, states.Q[0])
    eps = np.finfo(float).eps
    for i in range(0, 600, 40):
        q = states.Q[i]
        J6 = robot.pose_jacobian(q)
        kappa = np.linalg.cond(J6.T @ J6 + b.POSTURE_COST**2 * np.eye(robot.n))
        v_mink = mink_peer.step(q, mink_peer.target(rotations[i], states.X[i]))
        v_pink = pink_peer.step(q, pink_peer.target(rotations[i], states.X[i]))
        assert np.linalg.norm(v_mink - v_pink) <= 10 * eps * kappa * np.linalg.norm(v_mink)


def test_pose_posture_peers_achieve_the_commanded_twist() -> None:
    """Inside the limits and slow, both peers' steps give ``J v = u`` to first order, ``u`` the
    commanded twist ``K [x* − x; rotvec(R* Rᵀ)]`` (world frame, as qpik's pose case). Their SE(3)
    log differs from this error at second order (relative ~‖e‖ = 1e-3 here); the posture cost
    regularises the pose rows by ``(c_p/σ₆)² ≈ 6e-4`` (σ₆ ≈ 0.04 the smallest singular value of
    ``J`` at home) and pulls by ``c_p² ‖z‖ / σ₆²``: tolerance 1e-2 of ‖u‖."""
    from scipy.spatial.transform import Rotation

    from experiments import bench_step as b

    robot = BUILTIN["panda"]()
    q_ref = b.home(robot)
    peers = _pose_posture_peers(robot, q_ref)
    rng = np.random.default_rng(32)
    for _ in range(3):
        q = q_ref + rng.normal(scale=1e-3, size=robot.n)  # [rad]: z = K_p (q_ref − q) small
        T = robot.transform(q)
        target_x = T[:3, 3] + rng.normal(scale=1e-3, size=3)  # [m]
        target_r = T[:3, :3] @ Rotation.from_rotvec(rng.normal(scale=1e-3, size=3)).as_matrix()
        turn = Rotation.from_matrix(target_r @ T[:3, :3].T).as_rotvec()
        u6 = b.GAIN * np.concatenate([target_x - T[:3, 3], turn])  # [m/s; rad/s]
        J6 = robot.pose_jacobian(q)
        for peer in peers:
            v = peer.step(q, peer.target(target_r, target_x))
            assert np.all(np.abs(v) < robot.limits.v_max)  # no limit shapes this step
            assert np.linalg.norm(J6 @ v - u6) <= 1e-2 * np.linalg.norm(u6)


def test_latency_tail_quick_runs_and_writes_its_files(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The tail study runs headless (no timing asserts): every workload under every affinity."""
    from experiments import latency_tail

    res = latency_tail.run(tmp_path, steps=40)
    assert (tmp_path / "latency_tail.json").exists() and (tmp_path / "latency_tail.md").exists()
    # 9 workloads under each affinity: any CPU, then each CPU alone (Linux)
    assert len(res["rows"]) == len(latency_tail.affinities()) * 9
    assert all(s["median_us"] > 0 for s in res["rows"].values())


def test_tasks_form_weighted_step_is_the_peers_pose_posture_step() -> None:
    """The bench's weighted tasks-form case (``PoseTask`` + ``PostureTask`` of weight
    ``c_p²``, ``λ`` = 1e-6 m) is the peers' ``FrameTask`` + ``PostureTask`` QP: their objective
    divided by ``dt²`` is ``‖J v − K e‖² + c_p² ‖v − K_p (q_ref − q)‖² + 1e-12 ‖v‖²`` (mink's
    damping in ``Δq = v dt``), qpik's twice ``½‖J v − u‖² + ½ c_p² ‖…‖² + ½ λ² ‖v − z‖²``
    (``z = 0``). Inside the limits (slow states near the posture target) the commands differ
    only by the error's definition, the SE(3) log against ``[p* − p; rotvec(R* Rᵀ)]``:
    relative ~``‖e‖`` = 1e-3 here, tolerance 1e-2 of ``‖v‖``."""
    pytest.importorskip("mink")
    from scipy.spatial.transform import Rotation

    from experiments import bench_step as b
    from qpik import ControllerConfig, QPController
    from qpik.tasks import PoseTask, PostureTask

    robot = BUILTIN["panda"]()
    q_ref = b.home(robot)
    peer = b.mink_pose_posture(robot, q_ref)
    # from rest, so no acceleration bound (the peers have none)
    ctrl = QPController(robot, ControllerConfig(dt=b.DT, limits={"a_max": 1e9}))
    posture = PostureTask(q_ref, gain=b.POSTURE_GAIN, weight=b.POSTURE_COST**2)
    rng = np.random.default_rng(33)
    for _ in range(3):
        q = q_ref + rng.normal(scale=1e-3, size=robot.n)  # [rad]
        T = robot.transform(q)
        target = np.eye(4)
        target[:3, 3] = T[:3, 3] + rng.normal(scale=1e-3, size=3)  # [m]
        target[:3, :3] = (
            T[:3, :3] @ Rotation.from_rotvec(rng.normal(scale=1e-3, size=3)).as_matrix()
        )
        ours = ctrl.step(
            q, np.zeros(robot.n), tasks=[PoseTask(target, gain=b.GAIN), posture], damping=1e-6
        )
        theirs = peer.step(q, peer.target(target[:3, :3], target[:3, 3]))
        assert not ours.active.any() and np.all(np.abs(theirs) < robot.limits.v_max)
        assert np.linalg.norm(ours.v - theirs) <= 1e-2 * np.linalg.norm(theirs)


def test_the_user_rows_case_is_feasible_and_binds() -> None:
    """The bench's user rows share a point with every state's joint box (its centre, with
    slack), so no step is left to the general path or falls back; and they bind on a share of
    the states (the case times the rows, not a box-only QP)."""
    from experiments import bench_step

    robot = BUILTIN["paper_arm"]()
    rng = np.random.default_rng(5)
    states = bench_step.closed_loop_states(robot, 300, rng)
    G = rng.normal(size=(bench_step.USER_ROWS, robot.n))
    rows = bench_step.feasible_rows(robot, states, G, bench_step.ROW_MARGIN)
    ctrl = bench_step.QPController(robot, bench_step._config("daqp"))
    for q, v, kw in zip(states.Q, states.V, rows, strict=True):
        box = ctrl.box(q, v)
        centre = 0.5 * (box.lo + box.hi)
        assert np.all(kw["G"] @ centre < kw["h"])  # the centre is strictly inside the rows
    audit = bench_step.audit_steps(ctrl, states, {}, rows)
    assert audit["steps"] == 300 and audit["fallback"] == 0
    if ctrl.engine != "numpy":
        assert audit["compiled"] == 300 and audit["general_path"] == 0
    assert audit["row_active"] >= 30  # [steps] the rows bind on at least a tenth of them


def test_tasks_cycle_parts_runs_on_the_program_it_profiles() -> None:
    """``experiments.tasks_cycle_parts`` (it reads the task program's buffers) still finds its
    program and times every part: each median positive and finite, the kernel inside the
    program's step, which is inside the controller's (no timing threshold: only the nesting
    of calls that contain one another)."""
    from experiments import tasks_cycle_parts
    from qpik.compiled.jit import HAVE_NUMBA

    med = tasks_cycle_parts.parts_medians("panda", calls=200)
    if not med:  # only where the step has no compiled path at all
        assert not HAVE_NUMBA
        pytest.skip("numba is not installed: no task program to profile")
    names = {"cycle", "set_target", "step", "program", "kernel", "dispatch", "kinematics",
             "rows", "box", "cascade"}  # fmt: skip
    assert set(med) == names
    assert all(np.isfinite(t) and t > 0.0 for t in med.values())
    assert med["kernel"] < med["program"] < med["cycle"]
