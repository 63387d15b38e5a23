r"""Robots from URDF: the serial chain from a base link to a tip link of a kinematic tree.

:func:`from_urdf` reads the file strictly (:mod:`qpik.robots.urdf_xml`: well-formed UTF-8 XML
only, every value checked where it is read, one-line errors naming the file, the line and the
element; geometry and meshes are not read) and walks the tree from the ``tip`` link up to the
``base`` link (default: the root). On that path:

* every ``<joint>`` contributes its ``<origin>`` (``xyz`` [m], ``rpy`` [rad], i.e.
  :math:`R = R_z(y) R_y(p) R_x(r)`), a 4×4 transform;
* ``fixed`` joints are folded into the transforms around them, so a flange or a rotated tool
  frame after the last moving joint is part of :math:`M_n`, and the tip is the ``tip`` link's
  own frame;
* ``revolute`` and ``continuous`` joints turn about their ``<axis>`` (any non-zero vector,
  default ``1 0 0``), ``prismatic`` joints slide along it; ``floating`` and ``planar`` joints,
  and ``<mimic>`` joints, are rejected, naming the joint.

The result is a :class:`UrdfRobot`, a :class:`~qpik.robots.tree.TreeChain` (kinematics, units and
the meaning of the manipulability with prismatic joints are documented there). Joint limits:
``lower``/``upper`` and ``velocity`` of each joint's ``<limit>`` (``±inf`` position limits for a
continuous joint; ``effort`` and ``<safety_controller>`` are not used). URDF has no acceleration
or jerk limits, so ``a_max`` and the optional ``j_max`` are arguments. Loading takes time
linear in the size of the file.

MuJoCo's URDF compiler is not used: it fuses bodies joined by fixed joints, and the tool frame
with them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import cast

import numpy as np

from .._resources import PACKAGE_PREFIX, resolve_shipped
from ..errors import ConfigError, MissingDependencyError, QPIKError
from .limits import JointLimits
from .tree import TreeChain, unit_axis
from .urdf_xml import Joint, Model, UrdfError, paused_gc, read_urdf

#: joint types a chain may contain, and whether they move
MOVING = ("revolute", "continuous", "prismatic")
EXAMPLE_ARM7 = "qpik:example_arm7.urdf"
EXAMPLE_ARM7_TIP = "tool"
_SHOWN = 24  # link names listed at most in an error message


class UrdfRobot(TreeChain):
    """A :class:`~qpik.robots.tree.TreeChain` read from a URDF (see :func:`from_urdf`).

    Extra attributes: ``base_link`` and ``tip_link`` (link names; poses are of the tip link's
    frame in the base link's frame) and ``source`` (the file, or ``"<string>"``).
    """

    def __init__(
        self,
        fixed: object,
        axis: object,
        prismatic: Sequence[bool] | np.ndarray,
        limits: JointLimits,
        *,
        joint_names: Sequence[str],
        name: str,
        base_link: str,
        tip_link: str,
        source: str = "<string>",
        compiled: bool | None = None,
    ) -> None:
        super().__init__(
            fixed, axis, prismatic, limits, joint_names=joint_names, name=name, compiled=compiled
        )
        self.base_link = str(base_link)
        self.tip_link = str(tip_link)
        self.source = str(source)

    def __repr__(self) -> str:
        return (
            f"UrdfRobot(name={self.name!r}, n={self.n}, base_link={self.base_link!r}, "
            f"tip_link={self.tip_link!r})"
        )

    def _replace(self, *, limits: JointLimits, compiled: bool | None) -> UrdfRobot:
        return UrdfRobot(
            self._fixed,
            self._axis,
            self._prismatic,
            limits,
            joint_names=self.joint_names,
            name=self.name,
            base_link=self.base_link,
            tip_link=self.tip_link,
            source=self.source,
            compiled=compiled,
        )


# ------------------------------------------------------------------------------ the chain
def _listing(names: Sequence[str], sort: bool = True) -> str:
    shown = (sorted(names) if sort else list(names))[:_SHOWN]
    more = f" (+{len(names) - _SHOWN} more)" if len(names) > _SHOWN else ""
    return f"{shown}{more}"


def _path(robot: Model, tip: str, base: str | None, label: str) -> tuple[list[Joint], str]:
    """The joints from ``base`` (default: the root above ``tip``) down to ``tip``, in order
    (dictionaries and sets: linear in the number of links)."""
    links = set(robot.links)
    for role, link in (("tip", tip), ("base", base)):
        if link is not None and link not in links:
            raise UrdfError(
                f"{role}={link!r} is not a link of URDF {label}; its links: {_listing(robot.links)}"
            )
    parent_joint: dict[str, Joint] = {}
    for joint in robot.joints:
        if joint.child in parent_joint:
            raise UrdfError(
                f"link {joint.child!r} of URDF {label} is the child of two joints "
                f"({parent_joint[joint.child].name!r}, {joint.name!r}, line {joint.line}): "
                "not a tree"
            )
        parent_joint[joint.child] = joint
    path, link, above, seen = [], tip, [tip], {tip}
    while link != base and link in parent_joint:
        joint = parent_joint[link]
        path.append(joint)
        link = joint.parent
        if link in seen:
            raise UrdfError(f"the joints above link {tip!r} of URDF {label} form a cycle")
        above.append(link)
        seen.add(link)
    if base is not None and link != base:
        raise UrdfError(
            f"tip={tip!r} is not reachable from base={base!r} in URDF {label}: the links from "
            f"the tip up to the root are {_listing(above, sort=False)}"
        )
    return path[::-1], link


def _limit_problem(joint: Joint, unit: str) -> str | None:
    """What is wrong with a moving joint's ``<limit>`` (``None``: nothing)."""
    lim = joint.limit
    if lim is None or lim.velocity is None:
        return f" has no <limit velocity=...>: the velocity limit [{unit}/s] must be given"
    if not (math.isfinite(lim.velocity) and lim.velocity > 0.0):
        return f": <limit velocity> must be finite and > 0 [{unit}/s], got {lim.velocity!r}"
    if joint.type == "continuous":
        return None
    if lim.lower is None or lim.upper is None:
        return f" has no <limit lower=... upper=...> [{unit}]"
    if not (lim.lower <= lim.upper) or math.isnan(lim.lower + lim.upper):
        return (
            f": <limit lower> must be <= upper [{unit}], got lower={lim.lower!r}, "
            f"upper={lim.upper!r}"
        )
    return None


def _joint_limits(joint: Joint, label: str) -> tuple[float, float, float]:
    """``(lower, upper, velocity)`` of a moving joint from its ``<limit>``, or a UrdfError."""
    unit = "m" if joint.type == "prismatic" else "rad"
    problem = _limit_problem(joint, unit)
    if problem is not None:  # the line is looked up only for the message
        where = f"joint {joint.name!r} ({joint.type}) of URDF {label}, line {joint.line}"
        raise UrdfError(where + problem)
    lim = joint.limit
    assert lim is not None and lim.velocity is not None
    if joint.type == "continuous":
        return -math.inf, math.inf, float(lim.velocity)
    assert lim.lower is not None and lim.upper is not None  # checked by _limit_problem
    return float(lim.lower), float(lim.upper), float(lim.velocity)


def _zero_axis(joints: list[Joint], axes: np.ndarray, label: str) -> None:
    """Raise naming the first joint whose axis is zero (:func:`~qpik.robots.tree.unit_axis`)."""
    for joint, axis in zip(joints, axes, strict=True):
        if unit_axis(axis) is None:
            raise UrdfError(
                f"joint {joint.name!r} of URDF {label}, line {joint.line}: <axis xyz> must be "
                f"a non-zero 3-vector, got {' '.join(f'{v:g}' for v in axis)}"
            )


def _build(
    robot: Model,
    tip: str,
    *,
    a_max: object,
    j_max: object | None,
    base: str | None,
    label: str,
    compiled: bool | None,
) -> UrdfRobot:
    for name, value in (("tip", tip), ("base", base)):
        if value is not None and not isinstance(value, str):
            raise UrdfError(f"{name} must be a link name (str), got {value!r}")
    path, base_link = _path(robot, tip, base, label)
    fixed, moving, bounds = [], [], []
    acc = None  # the transforms since the last moving joint (None: identity)
    for joint in path:
        acc = joint.origin if acc is None else acc @ joint.origin
        if joint.type == "fixed":
            continue
        if joint.type not in MOVING:
            raise UrdfError(
                f"joint {joint.name!r} of URDF {label} has type {joint.type!r} (line "
                f"{joint.line}); a chain may have {list(MOVING)} and fixed joints"
            )
        if joint.mimic is not None:
            raise UrdfError(
                f"joint {joint.name!r} of URDF {label} mimics joint {joint.mimic!r} (line "
                f"{joint.line}); coupled (mimic) joints are not supported"
            )
        bounds.append(_joint_limits(joint, label))
        moving.append(joint)
        fixed.append(acc)
        acc = None
    fixed.append(np.eye(4) if acc is None else acc)
    if not moving:
        raise UrdfError(
            f"no moving joint between base={base_link!r} and tip={tip!r} in URDF {label}"
        )
    axes = np.array([joint.axis for joint in moving])
    if not np.abs(axes).max(axis=1).all():
        _zero_axis(moving, axes, label)
    names = [joint.name for joint in moving]
    prismatic = [joint.type == "prismatic" for joint in moving]
    lo, hi, vel = (np.array(col) for col in zip(*bounds, strict=True))
    limits = JointLimits.create(len(names), lo, hi, vel, a_max, j_max)
    return UrdfRobot(
        np.array(fixed),
        axes,
        np.array(prismatic, dtype=bool),
        limits,
        joint_names=names,
        name=robot.name,
        base_link=base_link,
        tip_link=tip,
        source=label,
        compiled=compiled,
    )


# ------------------------------------------------------------------------------ public API
def resolve_urdf(path: str | Path) -> Path:
    """An existing URDF path: absolute, relative to the working directory, or ``qpik:NAME``."""
    text = str(path)
    if text.startswith(PACKAGE_PREFIX):
        return resolve_shipped(text, field="urdf", suffix=".urdf", error=UrdfError)
    p = Path(text).expanduser()
    if not p.is_file():
        what = "a directory, not a file" if p.is_dir() else "no such file"
        raise UrdfError(
            f"urdf={text!r}: {what} (resolved to {p.resolve()}; relative paths are taken "
            "from the working directory, and 'qpik:NAME' names a file shipped with qpik)"
        )
    return p.resolve()


def from_urdf(
    path: str | Path,
    tip: str,
    *,
    a_max: object,
    j_max: object | None = None,
    base: str | None = None,
    compiled: bool | None = None,
) -> UrdfRobot:
    """The serial chain from ``base`` to ``tip`` of a URDF file (module docstring).

    Parameters
    ----------
    path : str or Path
        The URDF: a path (absolute, or from the working directory) or ``"qpik:NAME"`` for a
        file shipped with qpik.
    tip : str
        Name of the end-effector link; poses and Jacobians are of its frame's origin.
    a_max : float or (n,) array
        Acceleration limits [rad/s² or m/s²], finite and > 0 (URDF has none).
    j_max : float or (n,) array, optional
        Jerk limits [rad/s³ or m/s³], finite and > 0.
    base : str, optional
        Name of the link whose frame is the world (default: the root link above ``tip``).
    compiled : bool, optional
        Kernel choice of :class:`~qpik.robots.tree.TreeChain` (default: compiled if numba is
        installed).

    Raises
    ------
    UrdfError
        Naming the link, the joint or the limit that is missing or unsupported.
    LimitsError
        For invalid ``a_max`` / ``j_max``.
    """
    resolved = resolve_urdf(path)
    try:
        data = resolved.read_bytes()
    except OSError as exc:
        raise UrdfError(f"urdf={str(path)!r}: cannot be read ({exc.strerror})") from None
    with paused_gc():
        robot = read_urdf(data, str(resolved))
        return _build(
            robot, tip, a_max=a_max, j_max=j_max, base=base, label=str(resolved), compiled=compiled
        )


def from_urdf_string(
    xml: str,
    tip: str,
    *,
    a_max: object,
    j_max: object | None = None,
    base: str | None = None,
    compiled: bool | None = None,
) -> UrdfRobot:
    """:func:`from_urdf` for a URDF document held in a string."""
    if not isinstance(xml, str):
        raise UrdfError(f"xml must be a URDF document (str), got {type(xml).__name__}")
    with paused_gc():
        robot = read_urdf(xml.encode(), "<string>")
        return _build(
            robot, tip, a_max=a_max, j_max=j_max, base=base, label="<string>", compiled=compiled
        )


def example_arm7(
    a_max: object = 10.0,  # [rad/s²]
    j_max: object | None = 1000.0,  # [rad/s³]
    *,
    compiled: bool | None = None,
) -> UrdfRobot:
    """The 7-DOF example arm shipped with qpik (``qpik/data/example_arm7.urdf``), tip ``tool``.

    An iiwa-like arm (link lengths 0.1575 to 0.045 m, iiwa 14 joint ranges and speeds), its
    flange 1.306 m above the base when stretched upward (``q = 0``, a singular configuration),
    with a tool frame 0.12 m beyond the flange, tilted 30° and turned -45° about the flange
    axis. ``a_max`` [rad/s²] and ``j_max`` [rad/s³] are ours (KUKA publishes neither).
    """
    return from_urdf(EXAMPLE_ARM7, EXAMPLE_ARM7_TIP, a_max=a_max, j_max=j_max, compiled=compiled)


# ------------------------------------------------------------------------------ config table
ROBOT_KEYS = ("urdf", "tip", "base", "a_max", "j_max", "name")


def urdf_robot_from_table(spec: Mapping[str, object]) -> UrdfRobot:
    """A :class:`UrdfRobot` from a ``[robot]`` table with a ``urdf`` key.

    The table, with every key it takes::

        [robot]
        urdf = "qpik:example_arm7.urdf"   # or a path (absolute, or from the working directory)
        tip = "tool"                      # end-effector link
        base = "base_link"                # optional: default the root link
        a_max = 10.0                      # [rad/s²], scalar or one per joint (URDF has none)
        j_max = 1000.0                    # [rad/s³], optional
        name = "my_arm"                   # optional label (default: the URDF's robot name)

    Raises
    ------
    ConfigError
        One line naming the key and what is valid.
    """
    unknown = sorted(set(spec) - set(ROBOT_KEYS))
    if unknown:
        raise ConfigError(
            f"robot: unknown key(s) {unknown} with robot.urdf; valid keys are {sorted(ROBOT_KEYS)}"
        )
    for key in ("urdf", "tip", "a_max"):
        if key not in spec:
            raise ConfigError(f"robot.{key} is required with robot.urdf (valid keys: {ROBOT_KEYS})")
    for key in ("urdf", "tip", "base", "name"):
        value = spec.get(key)
        if value is not None and not isinstance(value, str):
            raise ConfigError(f"robot.{key} must be a string, got {value!r}")
    try:
        robot = from_urdf(
            str(spec["urdf"]),
            str(spec["tip"]),
            a_max=spec["a_max"],
            j_max=spec.get("j_max"),
            base=cast("str | None", spec.get("base")),  # checked above
        )
    except MissingDependencyError:
        raise
    except (QPIKError, TypeError, ValueError) as exc:
        raise ConfigError(f"robot: {exc}") from exc
    if spec.get("name") is not None:
        robot.name = str(spec["name"])
    return robot
