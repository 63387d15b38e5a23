"""Solver options are validated when the solver is made, with one-line errors naming them."""

from __future__ import annotations

import numpy as np
import pytest

import qpik
from qpik import ConfigError, ControllerConfig, QPController
from qpik.solvers import make_solver

SOLVERS = qpik.available_solvers()

#: (solver, fast, options, words the message must contain)
BAD = [
    ("daqp", True, {"iter_limit": "10"}, ["iter_limit", "'10'", "integer"]),
    ("daqp", True, {"primal_tol": True}, ["primal_tol", "True", "number"]),
    ("daqp", False, {"no_such_setting": 1}, ["no_such_setting", "not an option of daqp"]),
    ("osqp", True, {"bogus": 1}, ["bogus", "osqp rejects it"]),
    ("osqp", True, {"eps_abs": "x"}, ["eps_abs", "'x'", "osqp"]),
    ("osqp", False, {"max_iter": -5}, ["max_iter", "-5", "osqp"]),
    ("proxqp", True, {"max_iter": -5}, ["max_iter", "-5", "proxqp"]),
    ("proxqp", True, {"eps_abs": "1e-9"}, ["eps_abs", "'1e-9'", "number"]),
    ("proxqp", False, {"max_iter_in": 3}, ["max_iter_in", "proxqp rejects it"]),
    ("clarabel", False, {"max_iter": 1.5}, ["max_iter", "1.5", "integer"]),
    ("clarabel", False, {"tol_gap_abs_typo": 1e-9}, ["tol_gap_abs_typo", "not an option"]),
    ("piqp", False, {"eps_abs": "small"}, ["eps_abs", "'small'", "number"]),
    ("piqp", False, {"epsabs": 1e-9}, ["epsabs", "not an option of piqp"]),
    ("quadprog", False, {"bogus": 1}, ["bogus", "not an option of quadprog"]),
]


@pytest.mark.parametrize(("solver", "fast", "options", "words"), BAD)
def test_bad_options_raise_one_line_naming_them(
    solver: str, fast: bool, options: dict, words: list[str]
) -> None:
    if solver not in SOLVERS:
        pytest.fail(f"{solver} is a test dependency and must be installed")
    with pytest.raises(ConfigError) as info:
        make_solver(solver, options, fast=fast)
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word in message, (word, message)


def test_bad_options_fail_at_construction_not_mid_run() -> None:
    robot = qpik.robots.paper_arm()
    with pytest.raises(ConfigError, match="iter_limit"):
        QPController(robot, ControllerConfig(solver="daqp", solver_options={"iter_limit": 2.5}))


@pytest.mark.parametrize(
    ("solver", "options"),
    [
        ("daqp", {"iter_limit": 50}),
        ("osqp", {"eps_abs": 1e-10, "max_iter": 5000}),
        ("proxqp", {"eps_abs": 1e-12, "max_iter": 100}),
        ("clarabel", {"max_iter": 100}),
        ("piqp", {"max_iter": 100}),
    ],
)
def test_valid_options_are_applied(solver: str, options: dict) -> None:
    s = make_solver(solver, options, fast=solver in ("daqp", "osqp", "proxqp"))
    held = getattr(s, "settings", None) or s.options  # type: ignore[attr-defined]
    assert all(held[k] == v for k, v in options.items())
    out = s.solve(qpik.solvers.QP(np.eye(2), np.array([-0.5, 2.0]), -np.ones(2), np.ones(2)))
    assert out.found and out.polished
    np.testing.assert_array_equal(out.x, [0.5, -1.0])  # exactly on the active bound
