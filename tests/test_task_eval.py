"""One forward pass per step for the tasks (qpik.robots.tip) and the checks of their rows.

* ``tip_kinematics`` against references: the DH chain's numpy 4x4 products (pose, Jacobian)
  and the numpy trace/SVD form of ``∇w`` (:func:`qpik.robots.manipulability_gradient_from`),
  and, bit for bit, the kernels the compiled hot path runs (one source);
* the cache: keyed on the values of ``q``, never stale, read-only arrays, one kernel call per
  controller step;
* robots without ``tip_kinematics`` (a user's robot, a subclass overriding a method, MuJoCo):
  the tasks call their methods and give the same rows;
* ``check_rows``: clean rows pass unchanged, bad rows of a user task raise as before;
* the rotation error kernel against scipy.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import panda_urdf, random_q
from scipy.spatial.transform import Rotation

from qpik import ControllerConfig, InvalidInputError, QPController, hotpath
from qpik.compiled import chain_arrays, kinematics
from qpik.hierarchy import evaluate_levels, parse_levels
from qpik.robots import (
    DHChain,
    example_arm7,
    from_urdf,
    manipulability_gradient_from,
    panda,
    paper_arm,
    ur5,
)
from qpik.robots.tip import TipKinematics
from qpik.tasks import (
    DampingTask,
    ManipulabilityTask,
    OrientationTask,
    PoseTask,
    PositionTask,
    PostureTask,
    TaskRows,
    rotation_error,
)
from qpik.tasks.base import check_rows, weight_sqrt
from qpik.testing import general_path

ROBOTS = {
    "panda_dh": panda,
    "paper_arm_dh": paper_arm,  # the standard convention, 5 joints
    "ur5_dh": ur5,
    "panda_urdf": lambda: from_urdf(panda_urdf(), "panda_hand", a_max=10.0),
    "example_arm7": example_arm7,
    "example_arm7_plain": lambda: example_arm7(compiled=False),
}


@pytest.fixture(params=sorted(ROBOTS))
def robot(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    return ROBOTS[request.param]()


def well_conditioned_q(robot, rng: np.random.Generator, cond_max: float = 100.0) -> np.ndarray:  # type: ignore[no-untyped-def]
    """A random ``q`` in the limits whose position Jacobian has ``cond(J) ≤ cond_max``."""
    while True:
        q = random_q(robot, rng)
        if np.linalg.cond(robot.jacobian(q)) <= cond_max:
            return q


def numpy_dh_kinematics(chain: DHChain, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose (4, 4) and world Jacobian ``[J_v; J_ω]`` (6, n) of a DH chain from its numpy link
    transforms ``base @ T_1 … T_n @ tool``: joint ``j``'s axis is the ``z`` of frame ``j − 1``
    (standard) or ``j`` (modified), ``J_v,j = z_j × (p_e − p_j)``."""
    links = chain._links(q + chain._offset)
    frames, t = [], chain.base.copy()
    for link in links:
        before = t
        t = t @ link
        frames.append(before if chain.convention == "standard" else t)
    pose = t @ chain.tool
    z = np.array([f[:3, 2] for f in frames])
    p = np.array([f[:3, 3] for f in frames])
    return pose, np.vstack([np.cross(z, pose[:3, 3] - p).T, z.T])


def numpy_hessian(jac6: np.ndarray) -> np.ndarray:
    """``H[i][:, j] = J_ω,min(i,j) × J_v,max(i,j)`` (n, 3, n), written directly."""
    n = jac6.shape[1]
    h = np.empty((n, 3, n))
    for i in range(n):
        for j in range(n):
            a, b = min(i, j), max(i, j)
            h[i, :, j] = np.cross(jac6[3:, a], jac6[:3, b])
    return h


# ------------------------------------------------------------------ the one forward pass
def test_tip_kinematics_matches_the_numpy_references(robot) -> None:  # type: ignore[no-untyped-def]
    """Pose and Jacobian to 1e-13 · reach of the numpy link products (the same products in
    another order, each ~1e-16 relative, ≤ 10 of them) for the DH chains; ∇w to 1e-12 relative
    of the numpy trace form: the trace form errs by ~ε·cond(J)² ≤ 2e-12 at cond ≤ 100, the
    kernel's Gram–Schmidt by ~ε·cond(J)."""
    rng = np.random.default_rng(40)
    for _ in range(8):
        q = well_conditioned_q(robot, rng)
        kin = robot.tip_kinematics(q)
        assert isinstance(kin, TipKinematics)
        assert kin.pose.shape == (4, 4) and kin.jacobian.shape == (6, robot.n)
        if isinstance(robot, DHChain):
            pose, jac6 = numpy_dh_kinematics(robot, q)
            scale = 1e-13 * max(1.0, float(np.abs(pose[:3, 3]).max()))
            np.testing.assert_allclose(kin.pose, pose, rtol=0, atol=scale)
            np.testing.assert_allclose(kin.jacobian, jac6, rtol=0, atol=scale)
        jac = kin.jacobian[:3]
        assert kin.w == pytest.approx(np.sqrt(np.linalg.det(jac @ jac.T)), rel=1e-12)
        want = manipulability_gradient_from(jac, numpy_hessian(kin.jacobian))
        np.testing.assert_allclose(kin.grad, want, rtol=0, atol=1e-12 * np.abs(want).max())
        np.testing.assert_array_equal(robot.hessian(q), numpy_hessian(kin.jacobian))


def test_tip_kinematics_is_the_hot_paths_forward_pass_bit_for_bit(robot) -> None:  # type: ignore[no-untyped-def]
    """The same kernels as the compiled hot path's kinematics (``fk_jac_grad_packed`` of a DH
    chain, ``tree_kinematics`` of a tree), compiled and plain: equal bit for bit."""
    rng = np.random.default_rng(41)
    n = robot.n
    dh = isinstance(robot, DHChain)
    arrays = chain_arrays.DHArrays if dh else chain_arrays.TreeArrays
    params = arrays.from_chain(robot).packed()
    plain = kinematics.plain_kernels()
    for _ in range(5):
        q = random_q(robot, rng)
        kin = robot.tip_kinematics(q)
        buf = np.zeros(kinematics.buffer_size.py_func(n))
        kernel = kinematics.fk_jac_grad_packed if dh else kinematics.tree_kinematics
        w = kernel(q, params, buf)
        x, J, grad, axes, _points, _basis = kinematics.unpack_buffer.py_func(buf, n)
        R = kinematics.unpack_rotation.py_func(buf, n)
        assert kin.w == w
        np.testing.assert_array_equal(kin.position, x)
        np.testing.assert_array_equal(kin.pose[:3, :3], R)
        np.testing.assert_array_equal(kin.pose[3], [0.0, 0.0, 0.0, 1.0])
        np.testing.assert_array_equal(kin.position_jacobian, J)
        np.testing.assert_array_equal(kin.jacobian[3:], axes.T)
        np.testing.assert_array_equal(kin.grad, grad)
        out = np.empty(kinematics.tip_size.py_func(n))
        kind = kinematics.KIND_DH if dh else kinematics.KIND_TREE
        assert plain.tip_kinematics_packed(q, params, kind, out) == kin.w
        np.testing.assert_array_equal(out[: 16 + 7 * n], np.concatenate(
            [kin.pose.ravel(), kin.jacobian.ravel(), kin.grad]
        ))  # fmt: skip


def test_protocol_methods_are_copies_of_the_one_pass(robot) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(42)
    q = random_q(robot, rng)
    kin = robot.tip_kinematics(q)
    got = {
        "pose": (robot.pose(q), kin.pose),
        "pose_jacobian": (robot.pose_jacobian(q), kin.jacobian),
        "position": (robot.position(q), kin.pose[:3, 3]),
        "jacobian": (robot.jacobian(q), kin.jacobian[:3]),
        "manipulability_gradient": (robot.manipulability_gradient(q), kin.grad),
    }
    x, J, w, grad = robot.kinematics(q)
    got |= {"kinematics.x": (x, kin.position), "kinematics.J": (J, kin.position_jacobian)}
    got["kinematics.grad"] = (grad, kin.grad)
    for name, (a, b) in got.items():
        np.testing.assert_array_equal(a, b, err_msg=name)
        assert a.flags.writeable and a.flags.c_contiguous, name
        a += 1.0  # a copy: the cached pass is untouched
    assert w == robot.manipulability(q) == kin.w
    assert robot.tip_kinematics(q) is kin
    np.testing.assert_array_equal(robot.pose(q), kin.pose)


# ------------------------------------------------------------------ the cache
def test_cache_is_keyed_on_the_values_of_q() -> None:
    robot = panda()
    fresh = panda()  # another instance: its own cache
    rng = np.random.default_rng(43)
    q = random_q(robot, rng)
    kin = robot.tip_kinematics(q)
    assert robot.tip_kinematics(q.copy()) is kin  # equal values, another array: a hit
    assert robot.tip_kinematics(list(q)) is kin
    with pytest.raises(ValueError, match="read-only"):
        kin.pose[0, 0] = 2.0
    with pytest.raises(ValueError, match="read-only"):
        kin.grad[0] = 2.0
    q[3] += 1e-3  # the same array, changed in place: not stale
    moved = robot.tip_kinematics(q)
    assert moved is not kin
    np.testing.assert_array_equal(moved.pose, fresh.tip_kinematics(q.copy()).pose)
    assert not np.array_equal(moved.pose, kin.pose)
    q2 = random_q(robot, rng)  # a new q
    np.testing.assert_array_equal(robot.jacobian(q2), fresh.jacobian(q2))
    # a read-only, a strided and an int q are served like any other
    strided = np.repeat(q2, 2)[::2]
    np.testing.assert_array_equal(robot.tip_kinematics(strided).jacobian, fresh.pose_jacobian(q2))
    frozen = q2.copy()
    frozen.flags.writeable = False
    np.testing.assert_array_equal(robot.tip_kinematics(frozen).pose, fresh.pose(q2))
    np.testing.assert_array_equal(robot.pose(np.zeros(7, dtype=int)), fresh.pose(np.zeros(7)))


def test_bad_q_raises_and_is_never_cached() -> None:
    robot = example_arm7()
    q = random_q(robot, np.random.default_rng(44))
    kin = robot.tip_kinematics(q)
    for bad, match in [
        (np.full(7, np.nan), "finite"),
        (np.zeros(6), r"shape \(7,\)"),
        (np.zeros((7, 1)), r"shape \(7,\)"),
        ([0.0] * 6 + [np.inf], "finite"),
    ]:
        with pytest.raises(InvalidInputError, match=match):
            robot.tip_kinematics(bad)
    assert robot.tip_kinematics(q) is kin


@pytest.mark.parametrize("compiled", [False, True], ids=["general path", "task program"])
def test_a_step_makes_one_forward_pass(monkeypatch: pytest.MonkeyPatch, compiled: bool) -> None:
    """PoseTask + PostureTask + ManipulabilityTask and the controller's own kinematics: one
    kernel call per step on the general path (four before: pose, pose Jacobian, ∇w, the step's
    x and w); none through the robot with a task program, whose kernel makes its own pass (every
    step answered there)."""
    if compiled and not hotpath.HAVE_NUMBA:
        pytest.skip("task programs need numba (qpik[fast])")
    for robot in (panda(), example_arm7()):
        calls = []
        kernel = robot._tip._kernel

        def counted(*args, kernel=kernel, calls=calls):  # type: ignore[no-untyped-def]
            calls.append(1)
            return kernel(*args)

        monkeypatch.setattr(robot._tip, "_kernel", counted)
        q = 0.5 * (robot.limits.q_min + robot.limits.q_max)
        tasks = [PoseTask(robot.pose(q + 0.05), 2.0), PostureTask(q, 1.0, 1e-3)]
        tasks.append(ManipulabilityTask(0.1))
        with general_path(not compiled):
            ctrl = QPController(robot, ControllerConfig(damping=1e-2))
        v = np.zeros(robot.n)
        for k in range(3):
            calls.clear()
            res = ctrl.step(q, v, tasks=tasks)
            assert len(calls) == (0 if compiled else 1)
            assert ctrl.compiled_steps == (k + 1 if compiled else 0)
            q, v = q + res.v * 1e-3, res.v


# ------------------------------------------------------------------ robots without it
class UserRobot:
    """A user's robot: the protocol's individual methods only (a DH chain underneath)."""

    def __init__(self, chain: DHChain) -> None:
        self._c = chain
        self.name, self.limits, self.n = "user", chain.limits, chain.n
        self.calls: list[str] = []
        for name in ("pose", "pose_jacobian", "position", "jacobian", "kinematics"):
            setattr(self, name, self._logged(name))
        self.check_q = chain.check_q

    def _logged(self, name: str):  # type: ignore[no-untyped-def]
        def call(q):  # type: ignore[no-untyped-def]
            self.calls.append(name)
            return getattr(self._c, name)(q)

        return call


def _tasks(robot) -> list:  # type: ignore[no-untyped-def]
    q0 = 0.5 * (robot.limits.q_min + robot.limits.q_max)
    return [
        PoseTask(robot.pose(q0 + 0.1), 2.0, position_weight=[1.0, 2.0, 3.0]),
        PositionTask(robot.position(q0 - 0.1), 1.5, feedforward=[0.01, 0.0, -0.02]),
        OrientationTask(robot.pose(q0)[:3, :3], 0.7, weight=np.diag([1.0, 0.5, 0.2])),
        PostureTask(q0, 1.0, 1e-3),
        DampingTask(1e-4),
        ManipulabilityTask(0.1),
    ]


def test_a_robot_without_tip_kinematics_gets_the_same_rows() -> None:
    chain = panda()
    user = UserRobot(chain)
    assert not hasattr(user, "tip_kinematics")
    q = random_q(chain, np.random.default_rng(45))
    for task in _tasks(chain):
        user.calls.clear()
        a, b = task.compute(chain, q), task.compute(user, q)
        for field in ("jacobian", "velocity", "weight"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
        want = {
            PoseTask: ["pose", "pose_jacobian"],
            PositionTask: ["position", "jacobian"],
            OrientationTask: ["pose", "pose_jacobian"],
            ManipulabilityTask: ["kinematics"],
        }.get(type(task), [])
        assert user.calls == want, type(task).__name__
    ctrl_a, ctrl_b = QPController(chain), QPController(user)
    tasks = _tasks(chain)
    res_a = ctrl_a.step(q, np.zeros(7), tasks=tasks)
    res_b = ctrl_b.step(q, np.zeros(7), tasks=tasks)
    np.testing.assert_allclose(res_b.v, res_a.v, rtol=0, atol=1e-12)


def test_a_subclass_overriding_a_method_is_called() -> None:
    """A subclass that moves the tip (overrides ``pose``, ``pose_jacobian``) but not
    ``tip_kinematics``: the tasks use its methods, not the inherited pass."""
    shift = np.array([0.0, 0.0, 0.1])  # [m], along the world z

    class Shifted(DHChain):
        def pose(self, q):  # type: ignore[no-untyped-def]
            t = super().pose(q)
            t[:3, 3] += shift
            return t

        def pose_jacobian(self, q):  # type: ignore[no-untyped-def]
            return super().pose_jacobian(q)

    base = panda()
    robot = Shifted(base.rows, base.limits, convention=base.convention, tool=base.tool)
    assert robot.tip_kinematics is None and base.tip_kinematics is not None
    q = random_q(base, np.random.default_rng(46))
    target = base.pose(q)
    u = PoseTask(target, 1.0).compute(robot, q).velocity
    np.testing.assert_allclose(u[:3], -shift, rtol=0, atol=1e-15)


def test_a_mujoco_robot_gets_the_dh_chains_rows() -> None:
    """MuJoCo's kinematics of the Panda against the DH chain: 1e-12 (test_robot_protocol)."""
    pytest.importorskip("mujoco")
    from qpik.robots.mujoco import MujocoRobot

    chain = panda()
    mj = MujocoRobot.from_chain(chain)
    q = random_q(chain, np.random.default_rng(47))
    for task in _tasks(chain):
        a, b = task.compute(chain, q), task.compute(mj, q)
        np.testing.assert_allclose(b.jacobian, a.jacobian, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.velocity, a.velocity, rtol=0, atol=1e-11)


# ------------------------------------------------------------------ the rows' checks
def test_levels_equal_the_formulas() -> None:
    """``evaluate_levels`` of PoseTask + PostureTask: ``A = [W^{1/2} J; √w_p I]``,
    ``b = [W^{1/2} K e; √w_p K_p (q* − q)]``, the error from scipy's rotation vector (the
    kernel agrees with it to ~1e-15, see below)."""
    robot = panda()
    rng = np.random.default_rng(48)
    q, q_star = random_q(robot, rng), random_q(robot, rng)
    target = robot.pose(random_q(robot, rng))
    w_pos, w_rot, w_post = np.array([1.0, 2.0, 4.0]), 0.25, 1e-2
    tasks = [PoseTask(target, 2.0, w_pos, w_rot), PostureTask(q_star, 1.5, w_post)]
    (level,), z = evaluate_levels(parse_levels(tasks), robot, q)
    assert z is None
    pose, jac = robot.pose(q), robot.pose_jacobian(q)
    rotvec = Rotation.from_matrix(target[:3, :3] @ pose[:3, :3].T).as_rotvec()
    e = np.concatenate([target[:3, 3] - pose[:3, 3], rotvec])
    s = np.sqrt(np.concatenate([w_pos, [w_rot] * 3]))
    np.testing.assert_allclose(level.A[:6], s[:, None] * jac, rtol=0, atol=1e-15)
    np.testing.assert_allclose(level.A[6:], np.sqrt(w_post) * np.eye(7), rtol=0, atol=0)
    np.testing.assert_allclose(level.b[:6], s * 2.0 * e, rtol=0, atol=1e-13)
    np.testing.assert_allclose(level.b[6:], np.sqrt(w_post) * 1.5 * (q_star - q), atol=1e-15)


def test_clean_rows_pass_unchanged_and_bad_user_rows_raise() -> None:
    n = 4
    good = TaskRows(np.ones((2, n)), np.zeros(2), np.array([1.0, 2.0]))
    assert check_rows("t", good, n) is good
    listed = check_rows("t", TaskRows([[1, 0, 0, 0]], [0.5], 1.0), n)  # converted, as before
    assert listed.jacobian.dtype == np.float64 and listed.weight.shape == (1,)
    matrix_w = np.array([[2.0, 0.5], [0.5, 1.0]])
    assert check_rows("t", TaskRows(np.ones((2, n)), np.zeros(2), matrix_w), n).weight is matrix_w
    nan_j = np.ones((2, n))
    nan_j[1, 2] = np.nan
    bad = [
        (TaskRows(np.ones((2, n + 1)), np.zeros(2), np.ones(2)), r"jacobian must have shape"),
        (TaskRows(nan_j, np.zeros(2), np.ones(2)), "jacobian must be finite"),
        (TaskRows(np.ones((2, n)), np.array([0.0, np.inf]), np.ones(2)), "velocity must be"),
        (TaskRows(np.ones((2, n)), np.zeros(3), np.ones(2)), r"velocity must have shape \(2,\)"),
        (TaskRows(np.ones((2, n)), np.zeros(2), np.array([1.0, -1.0])), "weight must be >= 0"),
        (TaskRows(np.ones((2, n)), np.zeros(2), np.array([[1.0, 2.0], [0.0, 1.0]])), "symmetric"),
        (TaskRows(np.ones((2, n)), np.zeros(2), np.array([[1.0, 2.0], [2.0, 1.0]])), "semi-def"),
        (TaskRows(np.ones((2, n)), np.zeros(2), np.ones(2), np.full(2, np.nan)), "scalable"),
        ((np.ones((2, n)), np.zeros(2), np.ones(2)), "must return a qpik.tasks.TaskRows"),
    ]
    for rows, match in bad:
        with pytest.raises(InvalidInputError, match=match):
            check_rows("tasks[0] (Mine)", rows, n)
    # a weight checked once and then changed in place is checked again
    w = np.array([1.0, 2.0])
    rows = TaskRows(np.ones((2, n)), np.zeros(2), w)
    assert check_rows("t", rows, n) is rows
    w[1] = -2.0
    with pytest.raises(InvalidInputError, match="weight must be >= 0"):
        check_rows("t", rows, n)


def test_weight_root_is_kept_by_value() -> None:
    rng = np.random.default_rng(49)
    a = rng.normal(size=(4, 4))
    w = a @ a.T
    lam, vec = np.linalg.eigh(w)
    root = weight_sqrt(w)
    np.testing.assert_allclose(root @ root, w, rtol=0, atol=1e-12 * np.abs(w).max())
    np.testing.assert_array_equal(root, (vec * np.sqrt(lam)) @ vec.T)
    assert weight_sqrt(w.copy()) is root and not root.flags.writeable
    w[0, 0] += 1.0
    assert weight_sqrt(w) is not root
    np.testing.assert_array_equal(weight_sqrt(np.array([4.0, 9.0])), [2.0, 3.0])


def test_scalar_weights_broadcast_once() -> None:
    q = np.zeros(5)
    posture = PostureTask(np.ones(5), 1.0, 0.5)
    np.testing.assert_array_equal(posture.weight, np.full(5, 0.5))
    for weight in (0.3, [0.3]):
        rows = DampingTask(weight).compute(None, q)
        np.testing.assert_array_equal(rows.weight, np.full(5, 0.3))
        np.testing.assert_array_equal(rows.jacobian, np.eye(5))
        np.testing.assert_array_equal(rows.velocity, np.zeros(5))
    with pytest.raises(InvalidInputError, match=r"weight must be a scalar or have shape \(5,\)"):
        check_rows("t", DampingTask([0.1, 0.2]).compute(None, q), 5)


# ------------------------------------------------------------------ the rotation error
def test_rotation_error_is_scipys_rotation_vector() -> None:
    """Against ``Rotation.from_matrix(R* Rᵀ).as_rotvec()``: the same quaternion method in
    another order of the same ~30 products and sums, ``θ/sin(θ/2) ≤ π`` amplifying the
    quaternion's ~1e-16: 1e-14 rad. Angles from 1e-9 rad (the series branch) to π − 1e-6."""
    rng = np.random.default_rng(50)
    rot = Rotation.random(200, random_state=rng).as_matrix()
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    angles = np.concatenate([np.geomspace(1e-9, 1e-2, 50), rng.uniform(0, np.pi - 1e-6, 150)])
    for r, axis, angle in zip(rot, axes, angles, strict=True):
        target = Rotation.from_rotvec(angle * axis).as_matrix() @ r
        want = Rotation.from_matrix(target @ r.T).as_rotvec()
        np.testing.assert_allclose(rotation_error(target, r), want, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(rotation_error(np.eye(3), np.eye(3)), np.zeros(3))
    with pytest.raises(InvalidInputError, match=r"rotation must have shape \(3, 3\)"):
        rotation_error(np.eye(3), np.eye(4))


def test_a_bad_user_robot_gets_the_clear_error() -> None:
    """The built-in tasks trust only the compiled pass (CheckedRows); a user robot's arrays
    are checked in full, naming the task and the field."""
    chain = panda()
    q = random_q(chain, np.random.default_rng(51))
    wide, nan = UserRobot(chain), UserRobot(chain)
    wide.pose_jacobian = lambda q: np.zeros((6, 8))  # type: ignore[method-assign]
    nan.jacobian = lambda q: np.full((3, 7), np.nan)  # type: ignore[method-assign]
    pose_level = parse_levels([PoseTask(chain.pose(q), 1.0)])
    with pytest.raises(InvalidInputError, match=r"tasks\[0\] \(PoseTask\): jacobian must have"):
        evaluate_levels(pose_level, wide, q)
    position_level = parse_levels([PositionTask(chain.position(q), 1.0)])
    with pytest.raises(InvalidInputError, match=r"\(PositionTask\): jacobian must be finite"):
        evaluate_levels(position_level, nan, q)
    assert type(PoseTask(chain.pose(q)).compute(chain, q)) is not TaskRows  # CheckedRows
    assert type(PoseTask(chain.pose(q)).compute(wide, q)) is TaskRows


def test_task_constants_are_the_tasks_own() -> None:
    weight, target = np.array([1.0, 2.0, 3.0]), np.array([0.3, 0.1, 0.5])
    task = PositionTask(target, 1.0, weight=weight)
    weight[0], target[0] = -1.0, np.nan  # the caller's arrays change later
    np.testing.assert_array_equal(task.weight, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(task.target, [0.3, 0.1, 0.5])
    with pytest.raises(ValueError, match="read-only"):
        task.weight[0] = -1.0
    rows = task.compute(panda(), np.zeros(7))
    assert check_rows("t", rows, 7) is rows


def test_posture_rows_of_a_bad_q_are_checked_in_full() -> None:
    posture = PostureTask(np.zeros(3), 1.0)
    level = parse_levels([posture])
    (rows,), _ = evaluate_levels(level, None, np.array([0.1, 0.2, 0.3]))
    np.testing.assert_array_equal(rows.b, [-0.1, -0.2, -0.3])
    with pytest.raises(InvalidInputError, match=r"\(PostureTask\): velocity must be finite"):
        evaluate_levels(level, None, np.array([0.1, np.nan, 0.3]))


def test_a_pickled_robot_keeps_its_pass_and_drops_the_cache() -> None:
    import pickle

    for robot in (panda(), example_arm7()):
        q = random_q(robot, np.random.default_rng(52))
        kin = robot.tip_kinematics(q)
        copy = pickle.loads(pickle.dumps(robot))
        assert copy._tip._last is None
        np.testing.assert_array_equal(copy.tip_kinematics(q).jacobian, kin.jacobian)


def test_threads_sharing_a_robot_get_their_own_q() -> None:
    """One entry, replaced whole: a thread never reads another ``q``'s pass."""
    from concurrent.futures import ThreadPoolExecutor

    robot, reference = example_arm7(), example_arm7()
    qs = [random_q(robot, np.random.default_rng(60 + k)) for k in range(64)]
    want = [reference.pose_jacobian(q) for q in qs]
    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda q: robot.tip_kinematics(q).jacobian, qs * 4))
    for k, jac in enumerate(got):
        np.testing.assert_array_equal(jac, want[k % 64])


def test_check_rotation_reorthonormalises_as_scipy() -> None:
    """A target near a rotation (off by up to 1e-13, and by 1e-8: scipy's SVD projection)
    against scipy's ``from_matrix(r).as_matrix()``: the same quaternion formulas in another
    order, 1e-15; the result orthonormal to 1e-15."""
    from qpik.tasks.orientation import check_rotation

    rng = np.random.default_rng(53)
    for k, r in enumerate(Rotation.random(100, random_state=rng).as_matrix()):
        noisy = r + rng.normal(size=(3, 3)) * (1e-13 if k % 2 else 1e-8)
        got = check_rotation("target", noisy)
        want = Rotation.from_matrix(noisy).as_matrix()
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
        np.testing.assert_allclose(got @ got.T, np.eye(3), rtol=0, atol=1e-15)
