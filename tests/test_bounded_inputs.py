"""Bounded, strictly typed inputs: every limit and ``dt`` in a documented range, no bool,
string or complex taken for a number, absurd geometry rejected, read-only limits, and a limit
checker whose tolerance does not grow as ``dt`` shrinks."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import commanded_log

import qpik
from qpik import ConfigError, ControllerConfig, InvalidInputError, LimitsError
from qpik._validation import all_finite, both_finite, check_matrix, check_scalar, check_vector
from qpik.config import DT_RANGE
from qpik.motion.handover import checked_reference
from qpik.robots import DHChain, DHRow, JointLimits, from_table, paper_arm
from qpik.robots.chain import MAX_LENGTH
from qpik.robots.limits import RANGES
from qpik.sim.metrics import LIMIT_ATOL, check_limits
from qpik.sim.scenario import Scenario

BASE = {"q_min": -1.0, "q_max": 1.0, "v_max": 1.0, "a_max": 10.0, "j_max": 100.0}  # SI


# ------------------------------------------------------------------ ranges of limits and dt
@pytest.mark.parametrize("name", sorted(RANGES))
def test_each_rate_limit_is_bounded_with_the_range_in_the_message(name: str) -> None:
    low, high, unit = RANGES[name]
    for ok in (low, high):
        assert JointLimits.create(2, **(BASE | {name: ok})).__getattribute__(name)[0] == ok
    for bad in (low / 2, high * 2, 1e-310):
        with pytest.raises(LimitsError) as info:
            JointLimits.create(2, **(BASE | {name: bad}))
        msg = str(info.value)
        assert f"{name}={bad!r}" in msg and f"[{low:g}, {high:g}] {unit}" in msg, msg


def test_position_limits_are_bounded_or_a_continuous_joint() -> None:
    JointLimits.create(2, -1e3, 1e3, 1.0, 10.0)  # the ends of the range
    cont = JointLimits.create(2, -np.inf, np.inf, 1.0, 10.0)  # continuous joints
    assert np.all(np.isinf(cont.q_min)) and np.all(np.isinf(cont.q_max))
    with pytest.raises(LimitsError, match=r"q_max must be in \[-1000, 1000\] rad.*q_max=2000.0"):
        JointLimits.create(2, -1.0, 2e3, 1.0, 10.0)
    cases = [
        (np.inf, np.inf, r"q_min must be in \[-1000, 1000\] rad, or -inf.*q_min=inf"),
        (-np.inf, -np.inf, r"q_max must be in \[-1000, 1000\] rad, or \+inf.*q_max=-inf"),
        (-np.inf, 1.0, "both finite, or -inf and \\+inf"),
    ]
    for lo, hi, match in cases:
        with pytest.raises(LimitsError, match=match):
            JointLimits.create(2, lo, hi, 1.0, 10.0)


@pytest.mark.parametrize("dt", [1e-200, 0.5 * DT_RANGE[0], 2.0 * DT_RANGE[1], -1e-3])
def test_dt_outside_its_range_is_rejected_naming_the_range(dt: float) -> None:
    with pytest.raises(ConfigError, match=r"controller.dt=.*\[1e-05, 1\]"):
        ControllerConfig.from_dict({"dt": dt})


def test_dt_at_the_ends_of_its_range_is_accepted() -> None:
    for dt in DT_RANGE:
        assert ControllerConfig.from_dict({"dt": dt}).dt == dt


def _steps(ctrl: qpik.QPController, rng: np.random.Generator, n_steps: int) -> None:
    q, v = np.full(ctrl.n, 0.5), np.zeros(ctrl.n)
    for _ in range(n_steps):
        res = ctrl.step(q, v, rng.normal(0.0, 0.05, 3))
        box = res.box
        assert np.all(np.isfinite(res.v)) and np.all(np.isfinite(box.lo))
        assert np.all(np.isfinite(box.hi)) and np.all(box.lo <= box.hi)
        assert np.all(res.v >= box.lo) and np.all(res.v <= box.hi), (res.v, box)
        q, v = q + res.v * ctrl.config.dt, res.v


@pytest.mark.parametrize("corner", ["low", "high"])
@pytest.mark.parametrize("dt", DT_RANGE)
@pytest.mark.parametrize(("solver", "fast_path"), [("daqp", True), ("osqp", False)])
def test_the_corners_of_the_ranges_give_a_finite_command_in_a_finite_box(
    corner: str, dt: float, solver: str, fast_path: bool
) -> None:
    """Every rate limit at the low (or high) end of its range, at the shortest and longest
    period: the box stays finite and non-empty and the command inside it (the NaN box of
    ``a_max = 1e-310``, ``dt = 1e-200`` cannot be configured any more)."""
    if solver not in qpik.available_solvers():
        pytest.fail(f"{solver} is a test dependency and must be installed")
    end = 0 if corner == "low" else 1
    limits = {name: RANGES[name][end] for name in RANGES}
    cfg = ControllerConfig.from_dict(
        {"dt": dt, "solver": solver, "fast_path": fast_path, "use_jerk": True, "limits": limits}
    )
    _steps(qpik.QPController(paper_arm(), cfg), np.random.default_rng(7), n_steps=4)


# ------------------------------------------------------------------------- check_limits
def test_check_limits_tolerance_does_not_grow_as_dt_shrinks() -> None:
    """37 rad/s against v_max = 1 rad/s is a violation at every dt (a tolerance of the form
    ``8 ε 2 / dt`` rad/s, the rounding of a difference quotient, is 3.6e3 rad/s at 1e-18 s)."""
    robot = paper_arm()
    v = np.zeros((3, 5))
    v[1, 0] = 37.0  # [rad/s]
    for dt in (1e-3, 1e-18):
        report = check_limits(commanded_log(robot, v, dt), robot)
        assert report.counts["velocity_commanded"] == 1, (dt, report.counts)


def test_check_limits_tolerance_is_the_documented_constant() -> None:
    robot = paper_arm()  # v_max = 1 rad/s
    tol = LIMIT_ATOL["velocity"] + 1e-9 * 1.0  # [rad/s], absolute + relative to v_max
    for dt, expected in ((1e-2, 0), (1e-5, 0), (1e-2, 1), (1e-5, 1)):
        excess = 0.5 * tol if expected == 0 else 2.0 * tol
        v = np.zeros((3, 5))
        v[1, 2] = 1.0 + excess
        log = commanded_log(robot, v, dt)
        report = check_limits(log, robot)
        assert report.counts["velocity_commanded"] == expected, (dt, excess)
        assert report.resolution["velocity"] > 0.0  # the rounding is reported, not added


# ------------------------------------------------------------------------------ geometry
@pytest.mark.parametrize(
    ("row", "match"),
    [
        ((1e160, 0.1, 0.0), r"DH row 0: d=1e\+160 m is out of range; valid: \|d\| <= 100 m"),
        ((0.0, -1e160, 0.0), r"DH row 0: a=-1e\+160 m .*\|a\| <= 100 m"),
        ((0.0, 0.1, 1e20), r"alpha=1e\+20 rad .*\|alpha\| <= 1000 rad"),
        ((0.0, 0.1, 0.0, np.inf), "DH row 0 must be finite"),
        ((0.0, "0.1", 0.0), "DH row 0 must be numeric"),
        ((0.0, True, 0.0), "not a bool"),
    ],
)
def test_absurd_dh_rows_are_rejected(row: tuple, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        DHChain([row, (0.0, 0.1, 0.0)], JointLimits.create(2, **BASE))


def test_base_and_tool_translations_are_bounded() -> None:
    far = np.eye(4)
    far[0, 3] = 1e160  # [m]
    for key in ("base", "tool"):
        with pytest.raises(InvalidInputError, match=f"{key} translation must be within 100 m"):
            DHChain([(0.0, 0.1, 0.0)], JointLimits.create(1, **BASE), **{key: far})
    limits = {"q_min": -1.0, "q_max": 1.0, "v_max": 1.0, "a_max": 10.0}
    with pytest.raises(ConfigError, match=r"robot.tool_z must be a finite number in \[-100, 100"):
        from_table({"dh": [[0.0, 0.1, 0.0]], "limits": limits, "tool_z": 1e160})


def test_the_largest_allowed_geometry_still_steps_finitely() -> None:
    """Links of MAX_LENGTH: the closed form and the QP give finite commands in the box."""
    rows = [DHRow(0.0, 0.0, np.pi / 2)] + [DHRow(MAX_LENGTH, MAX_LENGTH, 0.0)] * 4
    robot = DHChain(rows, JointLimits.create(5, -np.pi, np.pi, 1.0, 10.0))
    rng = np.random.default_rng(3)
    for solver, fast_path in (("daqp", True), ("osqp", False)):
        cfg = ControllerConfig(solver=solver, fast_path=fast_path)
        _steps(qpik.QPController(robot, cfg), rng, n_steps=3)
    v = qpik.dls_step(robot.jacobian(np.full(5, 0.5)), rng.normal(0.0, 1.0, 3), 0.01)
    assert np.all(np.isfinite(v))


# ---------------------------------------------------------------------- strict types
@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ({"dt": True}, "controller.dt=True: must be a number"),
        ({"damping": True}, "controller.damping=True: must be a number"),
        ({"dt": "0.001"}, "controller.dt='0.001': must be a number"),
        ({"use_jerk": "off"}, "controller.use_jerk='off': must be true or false"),
        ({"fast_path": 1}, "controller.fast_path=1: must be true or false"),
        ({"solver": 3}, "controller.solver=3: must be a string"),
        ({"limits": {"v_max": True}}, "controller.limits.v_max=True"),
        ({"limits": {"v_max": [1.0, True]}}, "not a bool"),
        ({"limits": {"a_max": "10"}}, "not a bool or a string"),
        ({"limits": {"q_min": np.inf, "q_max": np.inf}}, "controller.limits.q_min=inf"),
    ],
)
def test_controller_config_types_are_strict(data: dict, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        ControllerConfig.from_dict(data)
    assert fragment in str(info.value), str(info.value)


def test_an_integer_is_accepted_where_a_float_is_meant() -> None:
    cfg = ControllerConfig.from_dict({"dt": 1, "damping": 0, "limits": {"v_max": [1, 2, 1]}})
    assert cfg.dt == 1.0 and isinstance(cfg.dt, float) and cfg.damping == 0.0
    assert cfg.limits is not None and cfg.limits.v_max == [1.0, 2.0, 1.0]


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ({"seed": "1"}, "seed='1': must be an integer"),
        ({"seed": True}, "seed=True: must be an integer"),
        ({"seed": 1.0}, "seed=1.0: must be an integer"),
        ({"metrics": {"window_skip": np.inf}}, "metrics.window_skip=inf: must be finite"),
        ({"metrics": {"sync_tolerance": np.inf}}, "metrics.sync_tolerance=inf: must be finite"),
        ({"plant": {"gravity": "yes"}}, "plant.gravity='yes': must be true or false"),
        ({"tracking": {"duration": True}}, "tracking.duration=True: must be a number"),
        ({"trajectory": {"start": [0.07, "0", 0.06]}}, "trajectory.start.1='0'"),
        ({"cold_start": {"q_home": [0.5, 0.5, True, 0.5, 0.5]}}, "cold_start.q_home.2=True"),
        ({"cold_start": {"max_iterations": 2.5}}, "cold_start.max_iterations=2.5"),
    ],
)
def test_scenario_types_are_strict(data: dict, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        Scenario.from_dict(data)
    assert fragment in str(info.value), str(info.value)


def test_scenario_takes_toml_arrays_and_numpy_values() -> None:
    sc = Scenario.from_dict(
        {
            "seed": np.int64(3),
            "trajectory": {"start": [0.07, 0.03, 0.06]},  # a TOML array, for a tuple field
            "cold_start": {"q_home": np.full(5, 0.4)},
        }
    )
    assert sc.seed == 3 and sc.trajectory.start == (0.07, 0.03, 0.06)
    assert sc.cold_start.q_home == [0.4] * 5


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (np.array([0.1, 0.2 + 1e-3j, 0.0, 0.0, 0.0]), "got complex numbers"),
        ([0.1, 0.2, 0.0, 0.0, True], "not a bool"),
        (np.ones(5, dtype=bool), "got booleans"),
        (np.array([0.1, None, 0, 0, 0], dtype=object), "got object values"),
        ("0.1 0.2 0 0 0", "not a bool or a string"),
    ],
)
def test_vectors_reject_complex_bool_object_and_strings(value: object, match: str) -> None:
    with pytest.raises(InvalidInputError, match=f"q must be a numeric array.*{match}"):
        check_vector("q", value, 5)
    with pytest.raises(InvalidInputError, match="q must be a numeric array"):
        paper_arm().position(value)


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("fill", [0.0, 1.0, -3e150])
def test_the_finiteness_test_finds_every_non_finite_entry(bad: float, fill: float) -> None:
    """The dot-product test against ``np.isfinite`` (the reference): a non-finite entry at any index
    is found whatever the others hold (zeros, large values), without a floating-point warning."""
    for n in (1, 3, 5):
        ok = np.full(n, fill)
        assert all_finite(ok) and both_finite(ok, ok) and check_vector("q", ok, n) is ok
        assert all_finite(ok.reshape(n, 1))
        for i in range(n):
            x = ok.copy()
            x[i] = bad
            assert not all_finite(x) and not all_finite(x.reshape(1, n))
            assert not both_finite(x, ok) and not both_finite(ok, x)
            assert not both_finite(x, np.zeros(n)) and not both_finite(np.zeros(n), x)
            with pytest.raises(InvalidInputError, match="q must be finite"):
                check_vector("q", x, n)
            with pytest.raises(
                InvalidInputError, match=r"^trajectory T\.sample\(0\.5\) at t = 1 s"
            ):
                checked_reference(type("T", (), {})(), 1.0, 0.5, np.zeros(n), x)


@pytest.mark.filterwarnings("error")
def test_the_largest_finite_entries_pass_the_finiteness_test_without_a_warning() -> None:
    top = np.finfo(float).max
    for x in (np.array([1e200, -1e300, 0.0]), np.array([top, -top, top]), np.full(7, top)):
        assert all_finite(x) and both_finite(x, x) and check_vector("q", x, x.size) is x
    both = np.array([np.inf, -np.inf, 1.0])  # no inf − inf inside the test: no warning either
    assert not all_finite(both) and not both_finite(both, both)


@pytest.mark.filterwarnings("error")
def test_the_finiteness_test_matches_isfinite_on_random_arrays() -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        shape = tuple(rng.integers(1, 5, size=rng.integers(1, 3)))
        x = rng.normal(size=shape) * 10.0 ** rng.integers(-300, 308)
        mask = rng.random(shape) < 0.1
        x[mask] = rng.choice([np.nan, np.inf, -np.inf], size=int(mask.sum()))
        assert all_finite(x) is bool(np.isfinite(x).all())
        y = rng.normal(size=shape)
        assert both_finite(x, y) is bool(np.isfinite(x).all() and np.isfinite(y).all())


def test_scalars_reject_bool_and_strings_and_take_numpy_numbers() -> None:
    for bad in (True, "0.001", 1 + 0j, None):
        with pytest.raises(InvalidInputError, match="dt must be a number"):
            check_scalar("dt", bad)
    assert check_scalar("dt", np.float32(0.5)) == 0.5 and check_scalar("n", np.int64(3)) == 3.0


def test_non_finite_matrix_error_is_one_line_naming_the_entry() -> None:
    m = np.eye(3)
    m[1, 2] = np.nan
    with pytest.raises(InvalidInputError) as info:
        check_matrix("W", m, (3, 3))
    msg = str(info.value)
    assert "\n" not in msg and "entry [1, 2] is nan" in msg, msg
    bent = np.eye(4)
    bent[0, 0] = 2.0  # not a rotation
    with pytest.raises(InvalidInputError, match="rigid transform") as info:
        DHChain([(0.0, 0.1, 0.0)], JointLimits.create(1, **BASE), tool=bent)
    assert "\n" not in str(info.value)


# ------------------------------------------------------------------------ read-only limits
def test_limits_are_read_only_and_changed_only_by_a_new_object() -> None:
    robot = paper_arm()
    for name in ("q_min", "q_max", "v_max", "a_max", "j_max"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(robot.limits, name)[:] = 0.1
    ctrl = qpik.QPController(robot, ControllerConfig())
    with pytest.raises(ValueError, match="read-only"):
        ctrl.limits.v_max[0] = 0.1
    slower = robot.with_limits(robot.limits.with_overrides(v_max=0.1))
    np.testing.assert_array_equal(slower.limits.v_max, np.full(5, 0.1))
    np.testing.assert_array_equal(robot.limits.v_max, np.full(5, 1.0))  # untouched


def test_limits_copy_the_callers_arrays() -> None:
    v_max = np.array([1.0, 2.0])
    limits = JointLimits.create(2, -1.0, 1.0, v_max, 10.0)
    v_max[0] = 5.0  # the caller's array stays writable, and writing it changes nothing
    assert limits.v_max[0] == 1.0
    direct = JointLimits(np.array([-1.0]), np.array([1.0]), np.array([1.0]), np.array([10.0]))
    assert not direct.v_max.flags.writeable  # direct construction is validated and frozen too
    with pytest.raises(LimitsError, match="v_max must be finite and > 0"):
        JointLimits(np.array([-1.0]), np.array([1.0]), np.array([0.0]), np.array([10.0]))


@pytest.mark.parametrize("fast_path", [True, False])
def test_controller_step_rejects_a_complex_q_on_both_paths(fast_path: bool) -> None:
    ctrl = qpik.QPController(paper_arm(), ControllerConfig(fast_path=fast_path))
    q = np.full(5, 0.5) + 1e-3j  # the imaginary part must not be dropped silently
    with pytest.raises(InvalidInputError, match="q must be a numeric array of real numbers"):
        ctrl.step(q, np.zeros(5), np.zeros(3))


def test_general_controller_step_rejects_a_bool_damping() -> None:
    ctrl = qpik.QPController(paper_arm(), ControllerConfig(fast_path=False))
    with pytest.raises(InvalidInputError, match="damping must be a number"):
        ctrl.step(np.full(5, 0.5), np.zeros(5), np.zeros(3), damping=True)


def test_the_controllers_box_checks_its_inputs_and_is_the_python_box() -> None:
    """``QPController.box`` runs the compiled box kernel; it checks its inputs like ``step`` and
    gives the box of :func:`qpik.bounds.joint_box` (the Python formulas) on random states."""
    from qpik.bounds import joint_box

    robot = paper_arm()
    ctrl = qpik.QPController(robot, ControllerConfig(use_jerk=True))
    with pytest.raises(InvalidInputError, match=r"q must have shape \(5,\)"):
        ctrl.box(np.full(3, 0.5), np.zeros(5))
    with pytest.raises(InvalidInputError, match="v_prev must be finite"):
        ctrl.box(np.full(5, 0.5), np.full(5, np.nan))
    lim, dt = robot.limits, ctrl.config.dt
    rng = np.random.default_rng(5)
    for _ in range(200):
        q = rng.uniform(lim.q_min - 0.2, lim.q_max + 0.2)
        v = rng.uniform(-1.2, 1.2, 5) * lim.v_max
        a = rng.uniform(-1.0, 1.0, 5) * lim.a_max
        got, want = ctrl.box(q, v, a), joint_box(q, v, dt, lim, a, True)
        np.testing.assert_allclose(got.lo, want.lo, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.hi, want.hi, rtol=0, atol=1e-12)
