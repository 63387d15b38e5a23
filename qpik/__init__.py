"""qpik: constrained inverse-kinematics control of redundant arms.

The controller library (robots, limits, QP, solvers, controllers) is imported here; the
simulator (:mod:`qpik.sim`: plants, estimator, closed loop, logs, scenario, metrics) only when
one of its names is first used (``qpik.check_limits``), and :mod:`qpik.viz` when ``qpik.viz`` is.
"""

from __future__ import annotations

from typing import Any

from . import limits, motion, robots, tasks
from .bounds import JointBox, joint_box
from .cold_start import ColdStartResult, ColdStartStatus, cold_start
from .config import ControllerConfig
from .controller import DLSController, QPController, StepResult, StepStatus
from .dls import dls_step
from .errors import (
    ConfigError,
    InvalidInputError,
    LimitsError,
    MissingDependencyError,
    QPIKError,
    QPIKWarning,
    SlowPathWarning,
    SolverError,
    SolverNotFoundError,
)
from .solvers import available_solvers
from .step import LevelReport

__version__ = "0.1.0"

#: names exported from the simulator, imported on first use
_SIM_EXPORTS = {"check_limits": "qpik.sim.metrics"}


def __getattr__(name: str) -> Any:
    if name == "viz":  # pictures of motion (qpik.viz.live, qpik.viz.animate_log), on first use
        import importlib

        return importlib.import_module("qpik.viz")
    if name in _SIM_EXPORTS:
        import importlib

        value = getattr(importlib.import_module(_SIM_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'qpik' has no attribute {name!r}")


__all__ = [
    "ColdStartResult",
    "ColdStartStatus",
    "ConfigError",
    "ControllerConfig",
    "DLSController",
    "InvalidInputError",
    "JointBox",
    "LevelReport",
    "LimitsError",
    "MissingDependencyError",
    "QPController",
    "QPIKError",
    "QPIKWarning",
    "SlowPathWarning",
    "SolverError",
    "SolverNotFoundError",
    "StepResult",
    "StepStatus",
    "__version__",
    "available_solvers",
    "check_limits",
    "cold_start",
    "dls_step",
    "joint_box",
    "limits",
    "motion",
    "robots",
    "tasks",
]
