"""Built-in arms and construction of a chain from a table in a config.

Sources
-------
* ``paper_arm``: Table 1 of the Cold-Start paper, standard DH, ``L = 45, 35, 30, 25 mm``. The
  paper states no joint limits; the defaults here (``|q| <= π``, ``|q̇| <= 1 rad/s``,
  ``|q̈| <= 10 rad/s²``, ``|q⃛| <= 1000 rad/s³``) are ours and match the cold-start tests.
* ``ur5``: Universal Robots' published standard-DH table for the UR5 (CB3/e-Series);
  positions ``±2π rad``, speed ``π rad/s`` (180 °/s) on every joint. UR publishes no joint
  acceleration or jerk limit; we use ``a_max = 15 rad/s²`` and ``j_max = 1000 rad/s³``,
  documented here as our assumption.
* ``panda``: Franka Emika's published modified-DH table (flange at ``d = 0.107 m`` after joint
  7) and its published joint limits: position, velocity, acceleration and jerk.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .._validation import check_scalar, short_repr
from ..errors import ConfigError, InvalidInputError, QPIKError
from .chain import CONVENTIONS, MAX_LENGTH, DHChain, DHRow
from .limits import JointLimits
from .urdf import UrdfRobot, urdf_robot_from_table

PAPER_LINKS_M = (0.045, 0.035, 0.030, 0.025)  # L1..L4 [m], Table 1 of the paper


def paper_arm(
    v_max: float = 1.0,  # [rad/s]
    a_max: float = 10.0,  # [rad/s²]
    j_max: float | None = 1000.0,  # [rad/s³]
    q_lim: float = np.pi,  # [rad], symmetric position limit
) -> DHChain:
    """The paper's 5-DOF arm (Table 1), lengths in metres.

    Joint 1: ``(d=0, a=0, α=π/2)``; joints 2–5: ``(d=0, a=L_i, α=0)``. Stretched along ``x``
    (``q = 0``) it reaches ``(0.135, 0, 0) m``.
    """
    rows = [DHRow(0.0, 0.0, np.pi / 2)] + [DHRow(0.0, length, 0.0) for length in PAPER_LINKS_M]
    limits = JointLimits.create(5, -q_lim, q_lim, v_max, a_max, j_max)
    return DHChain(rows, limits, convention="standard", name="paper_arm")


def ur5() -> DHChain:
    """Universal Robots UR5, standard DH, published dimensions [m]."""
    d = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
    a = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
    alpha = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
    rows = [DHRow(di, ai, al) for di, ai, al in zip(d, a, alpha, strict=True)]
    limits = JointLimits.create(6, -2 * np.pi, 2 * np.pi, np.pi, 15.0, 1000.0)
    return DHChain(rows, limits, convention="standard", name="ur5")


PANDA_Q_MIN = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)  # [rad]
PANDA_Q_MAX = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)  # [rad]
PANDA_V_MAX = (2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100)  # [rad/s]
PANDA_A_MAX = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)  # [rad/s²]
PANDA_J_MAX = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)  # [rad/s³]


def panda() -> DHChain:
    """Franka Emika Panda, modified (Craig) DH, flange frame as end effector.

    Each row below is ``(d, a_{i-1}, α_{i-1})`` of Franka's table; the flange adds a fixed
    ``T_z(0.107 m)``.
    """
    rows = [
        DHRow(0.333, 0.0, 0.0),
        DHRow(0.0, 0.0, -np.pi / 2),
        DHRow(0.316, 0.0, np.pi / 2),
        DHRow(0.0, 0.0825, np.pi / 2),
        DHRow(0.384, -0.0825, -np.pi / 2),
        DHRow(0.0, 0.0, np.pi / 2),
        DHRow(0.0, 0.088, np.pi / 2),
    ]
    tool = np.eye(4)
    tool[2, 3] = 0.107
    limits = JointLimits.create(7, PANDA_Q_MIN, PANDA_Q_MAX, PANDA_V_MAX, PANDA_A_MAX, PANDA_J_MAX)
    return DHChain(rows, limits, convention="modified", tool=tool, name="panda")


BUILTIN = {"paper_arm": paper_arm, "ur5": ur5, "panda": panda}

_ROBOT_KEYS = {"name", "convention", "dh", "limits", "tool_z"}
_LIMIT_KEYS = {"q_min", "q_max", "v_max", "a_max", "j_max"}


def from_table(spec: Mapping[str, object]) -> DHChain | UrdfRobot:
    """Build a chain from a config table.

    ``spec`` is either ``{"name": "<builtin>"}`` (optionally with ``limits`` overrides) or a full
    description::

        name = "my_arm"
        convention = "standard"            # or "modified"
        dh = [[d, a, alpha, offset], ...]  # [m], [m], [rad], [rad]; offset optional
        tool_z = 0.0                       # [m], optional translation along the last z, |.| <= 100
        [limits]                           # scalars or per-joint lists, SI units, in the
                                           # ranges of qpik.robots.limits
        q_min = -3.14
        q_max = 3.14
        v_max = 1.0
        a_max = 10.0
        j_max = 1000.0                     # optional

    Raises
    ------
    ConfigError
        Naming the offending key and the valid choices.
    """
    if not isinstance(spec, Mapping):
        raise ConfigError(f"robot must be a table, got {type(spec).__name__}")
    if "urdf" in spec:  # a URDF chain (qpik.robots.urdf)
        return urdf_robot_from_table(spec)
    unknown = set(spec) - _ROBOT_KEYS
    if unknown:
        raise ConfigError(
            f"robot: unknown key(s) {sorted(unknown)}; valid keys are {sorted(_ROBOT_KEYS)}"
        )
    limits_spec = spec.get("limits", {})
    if not isinstance(limits_spec, Mapping):
        raise ConfigError(f"robot.limits must be a table, got {type(limits_spec).__name__}")
    bad = set(limits_spec) - _LIMIT_KEYS
    if bad:
        raise ConfigError(
            f"robot.limits: unknown key(s) {sorted(bad)}; valid keys are {sorted(_LIMIT_KEYS)}"
        )
    name = spec.get("name", "custom")
    if not isinstance(name, str):
        raise ConfigError(f"robot.name must be a string, got {name!r}")
    try:
        if "dh" not in spec:
            if name not in BUILTIN:
                raise ConfigError(
                    f"robot.name={name!r} is not a built-in arm ({sorted(BUILTIN)}) and no "
                    "robot.dh table was given"
                )
            robot = BUILTIN[str(name)]()
            if limits_spec:
                robot = robot.with_limits(robot.limits.with_overrides(**limits_spec))
            return robot
        convention = spec.get("convention", "standard")
        if convention not in CONVENTIONS:
            raise ConfigError(
                f"robot.convention must be one of {list(CONVENTIONS)}, got {convention!r}"
            )
        rows = spec["dh"]
        if not isinstance(rows, (list, tuple)) or not all(
            isinstance(r, (list, tuple)) for r in rows
        ):
            raise ConfigError("robot.dh must be a list of [d, a, alpha, offset] rows")
        n = len(rows)
        if n == 0:
            raise ConfigError("robot.dh must have at least one [d, a, alpha, offset] row, got 0")
        missing = {"q_min", "q_max", "v_max", "a_max"} - set(limits_spec)
        if missing:
            raise ConfigError(f"robot.limits is missing {sorted(missing)} (required with robot.dh)")
        limits = JointLimits.create(n, **limits_spec)
        tool = np.eye(4)
        tool[2, 3] = _tool_z(spec.get("tool_z", 0.0))
        return DHChain(rows, limits, convention=str(convention), tool=tool, name=str(name))
    except ConfigError:
        raise
    except (QPIKError, TypeError, ValueError) as exc:
        raise ConfigError(f"robot: {exc}") from exc


def _tool_z(value: object) -> float:
    """``robot.tool_z`` [m] as a float within ``±MAX_LENGTH``, or a ConfigError naming it."""
    try:
        return check_scalar("robot.tool_z", value, low=-MAX_LENGTH, high=MAX_LENGTH)
    except InvalidInputError:
        raise ConfigError(
            f"robot.tool_z must be a finite number in [{-MAX_LENGTH:g}, {MAX_LENGTH:g}] m (not a "
            f"bool or a string), got {short_repr(value)}"
        ) from None
