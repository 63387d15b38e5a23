"""Malformed robots never load, accepted inputs stay bounded, and every input goes through the
same checks: one test (or a group) per failure found by the adversarial round.

URDF files
----------
A URDF that is not well-formed XML is an error naming the file, the line and the column (an
XML parser that recovers drops the broken element and loads a different arm); so is a file
that is not UTF-8, one whose root is not ``<robot>``, and a directory given as the file. A NaN
or a 1e200 m origin names the joint, the line and the attribute. Nothing is printed.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import qpik
from qpik import ControllerConfig, QPController, StepStatus, dls_step
from qpik.controller import scale_into_box
from qpik.errors import InvalidInputError
from qpik.limits import LinearLimit
from qpik.robots import TreeChain, UrdfError, from_urdf, from_urdf_string
from qpik.robots.limits import JointLimits
from qpik.tasks import (
    DampingTask,
    OrientationTask,
    PoseTask,
    PositionTask,
    PostureTask,
    TaskRows,
)
from qpik.trajectory import TrajectorySample

LIM = '<limit lower="-2" upper="2" velocity="1"/>'


def _urdf(origin: str = 'xyz="0 0 0.3" rpy="0 0 0"', axis: str = "0 0 1") -> str:
    """A two-joint arm; the second joint's ``<origin>`` attributes and axis are the
    arguments (line 5)."""
    return "\n".join(
        [
            '<?xml version="1.0"?>',
            '<robot name="two">',
            '<link name="base"/><link name="l1"/><link name="tip"/>',
            f'<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>{LIM}'
            '<axis xyz="0 0 1"/><origin xyz="0 0 0.1"/></joint>',
            f'<joint name="j2" type="revolute"><parent link="l1"/><child link="tip"/>{LIM}'
            f'<origin {origin}/><axis xyz="{axis}"/></joint>',
            "</robot>",
        ]
    )


def _load(text: str | bytes, tmp_path: Path) -> object:
    path = tmp_path / "arm.urdf"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return from_urdf(path, "tip", a_max=1.0)


def test_a_well_formed_urdf_loads(tmp_path: Path) -> None:
    robot = _load(_urdf(), tmp_path)
    assert robot.n == 2  # type: ignore[attr-defined]
    q = np.zeros(2)
    assert np.allclose(robot.position(q), [0.0, 0.0, 0.4], atol=1e-15)  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (_urdf('xyz=0 0 0.3 rpy="0 0 0"'), r"arm\.urdf, line 5, column \d+: not well-formed XML"),
        (_urdf()[:-40], r"arm\.urdf, line \d+, column \d+: not well-formed XML"),  # truncated
        ("hello, not a URDF", r"arm\.urdf, line 1, column 1: not well-formed XML"),
        ("", r"arm\.urdf: empty file"),
        ('<sdf version="1.6"><model name="m"/></sdf>', r"root element is <sdf>; a URDF's root"),
        ("<robot><link name='a'/></robot>", r"<robot> has no name attribute"),
        (
            _urdf().replace("?>", "?><!DOCTYPE robot [<!ENTITY a 'b'>]>", 1),
            r"line 1: a <!DOCTYPE robot> is not accepted",
        ),
        (
            _urdf('xyz="nan 0 0.3"'),
            r"joint 'j2' of URDF .*arm\.urdf, line 5: <origin xyz> must be three finite numbers "
            r"\[m\], got 'nan 0 0.3'",
        ),
        (
            _urdf('xyz="1e200 0 0"'),
            r"joint 'j2' of URDF .*, line 5: <origin xyz> must be within 100 m on each axis",
        ),
        (_urdf('rpy="0 0"'), r"joint 'j2' .*line 5: <origin rpy> must be three finite numbers"),
        (  # 2 + 4 numbers: six in all, three per joint only on average
            _urdf('xyz="0 0 0.3 0"').replace('<origin xyz="0 0 0.1"/>', '<origin xyz="0 0"/>'),
            r"joint 'j1' .*line 4: <origin xyz> must be three finite numbers \[m\], got '0 0'",
        ),
        (
            '<robot name="x"><!DOCTYPE robot></robot>',  # a DOCTYPE where none may be
            r"line 1, column \d+: not well-formed XML",
        ),
        (_urdf(axis="0 0 0"), r"joint 'j2' .*line 5: <axis xyz> must be a non-zero 3-vector"),
        (_urdf(axis="0 inf 0"), r"joint 'j2' .*line 5: <axis xyz> must be three finite numbers"),
        (
            _urdf().replace('type="revolute"><parent link="l1"', 'type="hinge"><parent link="l1"'),
            r"joint 'j2' .*line 5: type='hinge' is not a URDF joint type \['revolute'",
        ),
        (
            _urdf().replace('<child link="tip"/>', '<child link="top"/>'),
            r"joint 'j2' .*line 5: its child link 'top' is not a <link> of the file",
        ),
        (
            _urdf().replace('<link name="tip"/>', '<link name="tip"/><link name="l1"/>'),
            r"line 3: link 'l1' is defined twice",
        ),
    ],
    ids=[
        "unquoted attribute",
        "truncated",
        "not XML",
        "empty",
        "wrong root",
        "robot without name",
        "doctype",
        "nan origin",
        "1e200 origin",
        "two rpy values",
        "counts that sum to three per joint",
        "misplaced doctype",
        "zero axis",
        "infinite axis",
        "unknown joint type",
        "undefined link",
        "link twice",
    ],
)
def test_malformed_urdf_is_one_line_naming_file_line_and_element(
    text: str, message: str, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(UrdfError, match=message) as info:
        _load(text, tmp_path)
    assert "\n" not in str(info.value)
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # no parser chatter


def test_non_utf8_urdf_is_refused(tmp_path: Path) -> None:
    latin = _urdf().replace('name="two"', 'name="bras_\u00e9"').encode("latin-1")
    with pytest.raises(UrdfError, match=r"not UTF-8 text .*byte 0xe9 at offset \d+ \(line 2\)"):
        _load(latin, tmp_path)
    declared = _urdf().replace('version="1.0"', 'version="1.0" encoding="ISO-8859-1"')
    with pytest.raises(UrdfError, match=r"names encoding 'ISO-8859-1'; URDF files are read as"):
        _load(declared, tmp_path)
    utf8 = _urdf().replace('name="two"', 'name="bras_\u00e9"')
    assert _load(utf8.encode("utf-8"), tmp_path).name == "bras_\u00e9"  # type: ignore[attr-defined]


def test_a_directory_is_not_called_missing(tmp_path: Path) -> None:
    with pytest.raises(UrdfError, match=r"urdf='.*': a directory, not a file"):
        from_urdf(tmp_path, "tip", a_max=1.0)


def test_a_tiny_axis_is_a_direction() -> None:
    """``(0, 1e-300, 0)`` is the y axis (its norm underflows, its direction does not)."""
    tiny = from_urdf_string(_urdf(axis="0 1e-300 0"), "tip", a_max=1.0)
    unit = from_urdf_string(_urdf(axis="0 1 0"), "tip", a_max=1.0)
    assert np.array_equal(tiny.axis, unit.axis)
    q = np.array([0.3, -0.7])
    assert np.array_equal(tiny.pose(q), unit.pose(q))
    direct = TreeChain(np.tile(np.eye(4), (2, 1, 1)), [[0.0, 1e-300, 0.0]], [False], _limits(1))
    assert np.array_equal(direct.axis, [[0.0, 1.0, 0.0]])


def _limits(n: int) -> JointLimits:
    return JointLimits.create(n, -2.0, 2.0, 1.0, 1.0)


@pytest.mark.parametrize(
    ("fixed", "message"),
    [
        (np.full((2, 4, 4), np.nan), r"fixed\[0\] \(the transform before joint 1\) must be finite"),
        (
            np.array([np.eye(4), np.eye(4) + np.eye(4, k=3) * 1e200]),
            r"fixed\[1\] translation must be within 100 m on each axis",
        ),
    ],
    ids=["nan", "1e200 m"],
)
def test_tree_chain_transforms_are_finite_and_bounded(fixed: np.ndarray, message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        TreeChain(fixed, [[0.0, 0.0, 1.0]], [False], _limits(1))


def test_a_long_chain_loads_the_right_arm(tmp_path: Path) -> None:
    """10,000 revolute joints about y, each 1 mm above the previous one: with every joint at
    ``α`` the tip is ``l Σ_{k<N} (sin kα, 0, cos kα)`` (joint ``k`` turns the links after it),
    a closed form (the sums of sines and cosines of an arithmetic progression)."""
    n, length, alpha = 10_000, 1e-3, 2e-4
    parts = ['<robot name="long">', '<link name="l0"/>']
    for i in range(n):
        parts.append(f'<link name="l{i + 1}"/>')
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
            f'<origin xyz="0 0 {length}"/><axis xyz="0 1 0"/>{LIM}</joint>'
        )
    parts.append("</robot>")
    path = tmp_path / "long.urdf"
    path.write_text("\n".join(parts), encoding="utf-8")
    robot = from_urdf(path, f"l{n}", a_max=1.0)
    assert robot.n == n and robot.joint_names[0] == "j0" and robot.joint_names[-1] == f"j{n - 1}"
    half = math.sin(n * alpha / 2) / math.sin(alpha / 2)
    expected = (
        length
        * half
        * np.array([math.sin((n - 1) * alpha / 2), 0.0, math.cos((n - 1) * alpha / 2)])
    )
    got = robot.position(np.full(n, alpha))
    # 10,000 rotations composed in double precision: ~n ε relative
    assert np.allclose(got, expected, rtol=0.0, atol=n * 1e-16 * n * length)


# --------------------------------------------------------------- extreme but finite values
SOLVERS = ["daqp", "proxqp", "osqp"]


class HugeRows:
    """A user's task whose rows are finite but enormous: ``s J`` and ``s u``."""

    def __init__(self, scale: float) -> None:
        self.scale = scale

    def compute(self, robot: object, q: np.ndarray) -> TaskRows:
        jac = robot.jacobian(q)  # type: ignore[attr-defined]
        return TaskRows(jac * self.scale, np.full(3, 0.01 * self.scale), np.ones(3))


def test_dls_step_of_huge_rows_equals_the_scaled_problem() -> None:
    """``J_λ u`` is unchanged by ``(J, u, λ) → (sJ, su, sλ)``: the 1e200 rows give the step of
    the rows divided by 1e200 (there ``J Jᵀ`` overflows and LAPACK was handed inf)."""
    robot = qpik.robots.paper_arm()
    jac = robot.jacobian(np.full(robot.n, 0.5))
    u = np.array([0.01, -0.02, 0.005])
    ref = dls_step(jac, u, 0.05)
    got = dls_step(1e200 * jac, 1e200 * u, 0.05e200)
    assert np.allclose(got, ref, rtol=1e-12, atol=0.0)
    tiny = dls_step(1e-200 * jac, 1e-200 * u, 0.05e-200)
    assert np.allclose(tiny, ref, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("strict", [False, True], ids=["weighted", "strict"])
@pytest.mark.parametrize("scale", [1e200, 1e160])
def test_huge_user_rows_give_a_finite_command_in_the_box(
    solver: str, strict: bool, scale: float
) -> None:
    """Rows whose QP overflows (``AᵀWA`` beyond 1e308) are not handed to any solver (proxqp
    never returned on them): the step is the closed-form fallback scaled into the box, says
    so, and is finite."""
    robot = qpik.robots.paper_arm()
    ctrl = QPController(robot, ControllerConfig(solver=solver, dt=1e-3))
    q, v = np.full(robot.n, 0.5), np.zeros(robot.n)
    tasks: list = [HugeRows(scale)]
    if strict:
        tasks = [tasks, [PostureTask(q)]]
    with np.errstate(over="ignore", invalid="ignore"):
        res = ctrl.step(q, v, tasks=tasks)
    assert res.status is StepStatus.FALLBACK
    assert "the QP is not finite" in res.message
    assert np.all(np.isfinite(res.v))
    assert np.all(res.v >= res.box.lo) and np.all(res.v <= res.box.hi)
    # the fallback is the closed form of the rows scaled into the box: the same as the rows
    # divided by the scale give (the closed form is scale-free)
    ref = dls_step(robot.jacobian(q), np.full(3, 0.01), ctrl.config.damping / scale)
    assert np.allclose(res.v, scale_into_box(ref, res.box), rtol=1e-9, atol=1e-15)


# ------------------------------------------------------------------ one input check
BAD_VECTORS = {
    "complex": lambda x: np.asarray(x) + 0j,
    "bool": lambda x: np.ones(np.shape(x), dtype=bool),
    "string": lambda x: np.asarray(x).astype(str),
}


@pytest.fixture(scope="module")
def cold_start() -> tuple[object, object]:
    robot = qpik.robots.paper_arm()
    ctrl = QPController(robot, ControllerConfig(dt=1e-3))
    return robot, qpik.motion.ColdStart(ctrl, np.array([0.070, 0.030, 0.060]))


@pytest.mark.parametrize("kind", sorted(BAD_VECTORS))
@pytest.mark.parametrize("field", ["q", "v_prev", "x_measured", "a_prev"])
def test_cold_start_step_rejects_non_real_inputs(
    kind: str, field: str, cold_start: tuple[object, object]
) -> None:
    _robot, move = cold_start
    args = {"q": np.full(5, 0.5), "v_prev": np.zeros(5), "x_measured": None, "a_prev": None}
    good = {
        "q": args["q"],
        "v_prev": args["v_prev"],
        "x_measured": np.zeros(3),
        "a_prev": args["v_prev"],
    }
    args[field] = BAD_VECTORS[kind](good[field])
    with pytest.raises(InvalidInputError, match=rf"^{field} must be"):
        move.step(**args)  # type: ignore[attr-defined]


@pytest.mark.parametrize("kind", sorted(BAD_VECTORS))
def test_pose_cold_start_rejects_a_non_real_measured_pose(kind: str) -> None:
    robot = qpik.robots.example_arm7()
    ctrl = QPController(robot, ControllerConfig(dt=1e-3))
    q = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])
    move = qpik.motion.PoseColdStart(ctrl, robot.pose(q))
    with pytest.raises(InvalidInputError, match=r"^x_measured must be"):
        move.step(q, np.zeros(7), x_measured=BAD_VECTORS[kind](robot.pose(q)))


@pytest.mark.parametrize("kind", sorted(BAD_VECTORS))
@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda bad: PoseTask(bad(np.eye(4))), "PoseTask.target"),
        (lambda bad: OrientationTask(bad(np.eye(3))), "OrientationTask.target"),
        (lambda bad: PositionTask(bad(np.zeros(3))), "PositionTask.target"),
        (lambda bad: PostureTask(bad(np.zeros(4))), "PostureTask.target"),
        (lambda bad: PositionTask(np.zeros(3), weight=bad(np.ones(3))), "PositionTask.weight"),
        (lambda bad: PoseTask(np.eye(4), feedforward=bad(np.ones(6))), "PoseTask.feedforward"),
        (lambda bad: DampingTask(bad(np.ones(4))), "DampingTask.weight"),
        (lambda bad: LinearLimit(bad(np.eye(2)), [1.0, 1.0]), "LinearLimit.G"),
    ],
)
def test_task_and_limit_constructors_reject_non_real_values(
    make: object, field: str, kind: str
) -> None:
    with pytest.raises(InvalidInputError, match=rf"^{field} must be"):
        make(BAD_VECTORS[kind])  # type: ignore[operator]


# ------------------------------------------------------------------------ messages
def test_an_infeasible_linear_limit_is_named_as_such() -> None:
    robot = qpik.robots.paper_arm()
    q, v = np.full(5, 0.5), np.zeros(5)
    for solver in SOLVERS:
        ctrl = QPController(robot, ControllerConfig(solver=solver, dt=1e-3))
        g = np.eye(5)[:1]
        res = ctrl.step(
            q, v, tasks=[PositionTask([0.1, 0.1, 0.1])], limits=[LinearLimit(g, [-10.0])]
        )
        assert res.status is StepStatus.FALLBACK
        assert res.message.startswith("the user rows are infeasible with the box: row 0 needs")
        assert np.all(res.v >= res.box.lo) and np.all(res.v <= res.box.hi)
        # two rows each feasible alone, not together: v0 <= -0.001 and -v0 <= -0.001
        both = LinearLimit(np.vstack([g, -g]), [-1e-3, -1e-3])
        res = ctrl.step(q, v, tasks=[PositionTask([0.1, 0.1, 0.1])], limits=[both])
        assert res.status is StepStatus.FALLBACK
        assert "no joint velocity in the box meets all 2 rows together" in res.message


class NanAfter:
    """A trajectory whose samples turn NaN after ``t > 0.01`` s of path time."""

    def sample(self, t: float) -> object:
        p = np.array([0.07, 0.03, 0.06]) * (np.nan if t > 0.01 else 1.0)
        return TrajectorySample(p, np.zeros(3), np.zeros(3))


def test_a_trajectory_returning_nan_is_named_with_its_time() -> None:
    robot = qpik.robots.paper_arm()
    ctrl = QPController(robot, ControllerConfig(dt=1e-3))
    move = qpik.motion.ColdStart(ctrl, np.array([0.070, 0.030, 0.060]), trajectory=NanAfter())
    q, v = np.full(5, 0.5), np.zeros(5)
    with pytest.raises(
        InvalidInputError,
        match=r"^trajectory NanAfter\.sample\(0\.01\d*\) at t = [\d.]+ s "
        r"returned a non-finite reference: position \[nan, nan, nan\]",
    ):
        for _ in range(20_000):
            step = move.step(q, v)
            v, q = step.v, q + step.v * 1e-3


# ------------------------------------------------------------------------ LinearLimit
def test_linear_limit_keeps_read_only_copies() -> None:
    g, h = np.eye(3)[:2].copy(), np.array([0.5, 0.5])
    limit = LinearLimit(g, h)
    g[0, 0], h[0] = 9.0, np.inf  # the caller's arrays change; the limit's do not
    assert limit.G[0, 0] == 1.0 and limit.h[0] == 0.5
    with pytest.raises(ValueError, match="read-only"):
        limit.h[1] = np.inf
    rows = limit.compute(None, np.zeros(3), 1e-3)
    assert np.array_equal(rows.G, np.eye(3)[:2]) and np.array_equal(rows.h, [0.5, 0.5])


def test_linear_limit_set_is_checked_like_the_constructor() -> None:
    limit = LinearLimit(np.eye(3)[:2], [0.5, 0.5])
    with pytest.raises(InvalidInputError, match=r"^LinearLimit\.h must be finite"):
        limit.set(np.eye(3)[:2], [np.inf, 0.5])
    with pytest.raises(InvalidInputError, match=r"^LinearLimit\.h must have shape \(2,\)"):
        limit.set(np.eye(3)[:2], [0.5])
    with pytest.raises(InvalidInputError, match=r"^LinearLimit\.G must be"):
        limit.set(np.eye(3)[:2] + 0j, [0.5, 0.5])
    assert np.array_equal(limit.h, [0.5, 0.5])  # nothing changed
    limit.set(2 * np.eye(3)[:1], [0.25])  # another number of rows
    assert limit.G.shape == (1, 3) and limit.h.tolist() == [0.25]


def test_linear_limit_rows_moving_every_cycle() -> None:
    """A bound ``-v_0 ≤ c_k`` moved every cycle with ``set`` gives the steps of a new limit
    each cycle (bitwise), and it binds (the free step has ``v_0 ≈ -0.67`` rad/s)."""
    robot = qpik.robots.paper_arm(v_max=1e3, a_max=1e9)
    q = np.array([0.3, 0.6, -0.4, 0.5, 0.2])
    task = [PositionTask(robot.position(q) + np.array([0.05, 0.0, -0.05]), 5.0)]
    a = QPController(robot, ControllerConfig(solver="daqp"))
    b = QPController(robot, ControllerConfig(solver="daqp"))
    free = a.step(q, np.zeros(5), tasks=task)
    assert free.v[0] < -0.3
    row = -np.eye(5)[:1]
    moving = LinearLimit(row, [0.0])
    for k in range(20):
        cap = 0.01 * (k + 1)
        moving.set(row, [cap])
        ra = a.step(q, np.zeros(5), tasks=task, limits=[moving])
        rb = b.step(q, np.zeros(5), tasks=task, limits=[LinearLimit(row, [cap])])
        assert np.array_equal(ra.v, rb.v)
        assert ra.v[0] == pytest.approx(-cap, abs=1e-9)  # the bound binds


def test_a_user_limit_with_read_only_rows_works() -> None:
    """daqp's wrapper needs writeable arrays: read-only rows are copied for it, not a fault."""

    class ReadOnly(qpik.limits.Limit):
        def compute(self, robot: object, q: np.ndarray, dt: float) -> qpik.limits.LimitRows:
            g, h = np.eye(5)[:1], np.array([0.01])
            g.flags.writeable = h.flags.writeable = False
            return qpik.limits.LimitRows(g, h)

    robot = qpik.robots.paper_arm(v_max=1e3, a_max=1e9)
    q = np.array([0.3, 0.6, -0.4, 0.5, 0.2])
    ctrl = QPController(robot, ControllerConfig(solver="daqp"))
    res = ctrl.step(
        q, np.zeros(5), tasks=[PositionTask(robot.position(q) + 0.05, 5.0)], limits=[ReadOnly()]
    )
    assert res.status is not StepStatus.FALLBACK and res.v[0] <= 0.01 + 1e-9


@pytest.mark.parametrize(
    "broken",
    ['xyz=0 0 0.3 rpy="0 0 0"', 'xyz="0 0 nan"'],
    ids=["unquoted attribute", "nan origin"],
)
def test_qpik_run_on_a_broken_urdf_is_one_line_exit_2(
    broken: str, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """The CLI's one-line error (before: the recovered parse ran a different arm, exit 0)."""
    from qpik.cli import main

    shipped = Path(qpik.__file__).parent / "data"
    urdf = (shipped / "example_arm7.urdf").read_text(encoding="utf-8")
    first = urdf.index('<origin xyz="', urdf.index("<joint "))  # the first joint's origin
    end = urdf.index("/>", first)
    (tmp_path / "arm.urdf").write_text(urdf[:first] + f"<origin {broken}" + urdf[end:])
    config = (shipped / "urdf_pose.toml").read_text(encoding="utf-8")
    config = config.replace('urdf = "qpik:example_arm7.urdf"', f'urdf = "{tmp_path / "arm.urdf"}"')
    (tmp_path / "run.toml").write_text(config, encoding="utf-8")
    rc = main(["run", "--config", str(tmp_path / "run.toml"), "--quiet"])
    out, err = capfd.readouterr()
    assert rc == 2
    lines = [line for line in (out + err).splitlines() if line.strip()]
    assert len(lines) == 1 and "arm.urdf, line" in lines[0], lines


@pytest.mark.parametrize("kind", ["position", "pose"])
def test_a_cold_start_to_the_farthest_accepted_target_plans_and_stays_finite(kind: str) -> None:
    """A start 100 m away on each axis (the largest accepted, far beyond the arm's reach): the
    planner's IK (iteration caps) and the controller give finite commands inside the box."""
    if kind == "pose":
        robot = qpik.robots.example_arm7()
        q = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])
        start = robot.pose(q)
        start[:3, 3] = [100.0, -100.0, 100.0]
        make = qpik.motion.PoseColdStart
    else:
        robot = qpik.robots.paper_arm()
        q = np.full(5, 0.5)
        start = np.array([100.0, 100.0, -100.0])
        make = qpik.motion.ColdStart
    move = make(QPController(robot, ControllerConfig(dt=1e-3)), start, q=q)
    v = np.zeros(robot.n)
    for _ in range(30):
        step = move.step(q, v)
        box = step.step.box if step.step is not None else None
        assert np.all(np.isfinite(step.v))
        if box is not None:
            assert np.all(step.v >= box.lo) and np.all(step.v <= box.hi)
        v, q = step.v, q + step.v * 1e-3
