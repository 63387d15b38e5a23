"""qpik: constrained inverse-kinematics control of redundant arms."""

from . import robots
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
    SolverError,
    SolverNotFoundError,
)
from .metrics import check_limits
from .solvers import available_solvers

__version__ = "0.1.0"

__all__ = [
    "ColdStartResult",
    "ColdStartStatus",
    "ConfigError",
    "ControllerConfig",
    "DLSController",
    "InvalidInputError",
    "JointBox",
    "LimitsError",
    "MissingDependencyError",
    "QPController",
    "QPIKError",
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
    "robots",
]
