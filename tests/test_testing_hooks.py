"""The public testing hooks: :mod:`qpik.testing` and the controllers' ``engine`` names."""

from __future__ import annotations

import pytest

import qpik
from qpik import hotpath
from qpik.config import ControllerConfig
from qpik.controller import DLSController, QPController
from qpik.testing import general_path


def test_general_path_builds_controllers_without_their_compiled_step() -> None:
    robot = qpik.robots.paper_arm()
    before = hotpath.ENABLED
    with general_path():
        qp, dls = QPController(robot, ControllerConfig()), DLSController(robot, ControllerConfig())
    assert (qp.engine, qp.tasks_engine, dls.engine) == ("numpy", "numpy", "numpy")
    assert hotpath.ENABLED is before
    if not hotpath.HAVE_NUMBA or not before:
        pytest.skip("no compiled step in this environment: nothing to compare with")
    qp, dls = QPController(robot, ControllerConfig()), DLSController(robot, ControllerConfig())
    assert qp.engine in ("daqp-direct", "daqp-model") and dls.engine == "compiled"
    with general_path(False):  # the default choice
        assert QPController(robot, ControllerConfig()).engine == qp.engine
    osqp = QPController(robot, ControllerConfig(solver="osqp"))
    assert osqp.engine == "osqp"


def test_general_path_restores_the_setting_after_an_error() -> None:
    before = hotpath.ENABLED
    with pytest.raises(RuntimeError), general_path():
        assert hotpath.ENABLED is False
        raise RuntimeError("inside")
    assert hotpath.ENABLED is before


def test_engine_is_read_only() -> None:
    ctrl = QPController(qpik.robots.paper_arm(), ControllerConfig())
    with pytest.raises(AttributeError):
        ctrl.engine = "numpy"  # type: ignore[misc]
