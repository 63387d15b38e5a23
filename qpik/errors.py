"""Exception and warning hierarchy.

Every error raised on purpose by qpik derives from :class:`QPIKError`, every warning it issues
on purpose from :class:`QPIKWarning`. Expected outcomes that are
not bugs (a bound-limited step, a solver fallback, an unreachable target) are reported through
status enums on result objects instead, never through exceptions.
"""

from __future__ import annotations


class QPIKError(Exception):
    """Root of all qpik exceptions."""


class InvalidInputError(QPIKError, ValueError):
    """An argument has the wrong shape, a non-finite value, or is out of its valid range."""


class ConfigError(QPIKError, ValueError):
    """A configuration (dict or TOML file) is malformed or fails validation."""


class LimitsError(InvalidInputError):
    """Joint limits are inconsistent (for example ``q_min > q_max`` or a negative ``v_max``)."""


class SolverNotFoundError(QPIKError, ValueError):
    """The requested QP solver is unknown or not installed."""


class SolverError(QPIKError, RuntimeError):
    """A QP solver failed in a way that cannot be recovered by the fallback."""


class MissingDependencyError(QPIKError, ImportError):
    """An optional dependency (a pip extra of qpik) is missing; the message names the extra."""


class SimulationDivergedError(QPIKError, RuntimeError):
    """A physics simulation became numerically unstable (non-finite or huge state).

    ``joint`` names the first joint found diverging, ``time`` is the simulated time [s] of the
    control step in which it happened, and ``detail`` carries the simulator's own message.
    """

    def __init__(self, message: str, *, joint: str, time: float, detail: str = "") -> None:
        super().__init__(message)
        self.joint = joint
        self.time = time
        self.detail = detail


class QPIKWarning(UserWarning):
    """Root of qpik's warnings (filter them with ``warnings.simplefilter(..., QPIKWarning)``)."""


class SlowPathWarning(QPIKWarning):
    """qpik takes a slower route than the one it is built for; the message names the route
    taken, why, and how to get the fast one back (for example a daqp release whose C layout the
    direct binding does not mirror)."""
