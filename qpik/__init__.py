"""qpik: constrained inverse-kinematics control of redundant arms."""

from . import robots
from .errors import (
    ConfigError,
    InvalidInputError,
    LimitsError,
    QPIKError,
    SolverError,
    SolverNotFoundError,
)

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "InvalidInputError",
    "LimitsError",
    "QPIKError",
    "SolverError",
    "SolverNotFoundError",
    "__version__",
    "robots",
]
