r"""Collision primitives, each in its own frame (the pose is given where the shape is attached).

* :class:`Sphere` ``radius`` about the origin;
* :class:`Capsule` ``radius`` about the segment from ``(0, 0, −length/2)`` to
  ``(0, 0, +length/2)`` (coal's and MuJoCo's convention: ``length`` is the cylinder part);
* :class:`Cylinder` ``radius``, axis ``z``, height ``length``, centred;
* :class:`Box` full edge lengths ``size = (x, y, z)``, centred (URDF's ``<box size>``);
* :class:`Plane` the half-space ``z ≤ 0`` of its frame (an obstacle only: a table top, a wall):
  the distance of a shape to it is the height of the shape's lowest point above it.

Units: metres. Bad values raise :class:`GeometryError` naming the field and what is valid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InvalidInputError

#: the shape names :func:`make_shape` knows
SHAPES = ("sphere", "capsule", "cylinder", "box", "plane")
MAX_SIZE = 100.0  # [m], the largest radius, length or box edge accepted

# integer codes of the shapes (the kernels of qpik.collision.kernels)
SPHERE, CAPSULE, CYLINDER, BOX, PLANE = range(5)


class GeometryError(InvalidInputError):
    """Collision geometry is invalid: a negative or non-finite size, an unknown shape, a pair
    naming a missing link."""


def _size(where: str, field: str, value: Any, *, zero: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise GeometryError(f"{where}: {field} must be a number [m], got {value!r}") from None
    low = "0" if zero else "> 0"
    if not math.isfinite(x) or x < 0.0 or (x == 0.0 and not zero) or x > MAX_SIZE:
        raise GeometryError(
            f"{where}: {field}={x!r} is invalid; valid: finite, {low} and <= {MAX_SIZE:g} m"
        )
    return x


@dataclass(frozen=True)
class Sphere:
    """A sphere of ``radius`` [m] > 0."""

    radius: float
    kind = SPHERE

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _size("Sphere", "radius", self.radius))

    @property
    def half_length(self) -> float:
        """Half the core segment's length [m]: 0."""
        return 0.0


@dataclass(frozen=True)
class Capsule:
    """A capsule: ``radius`` [m] > 0 about a ``length`` [m] ≥ 0 segment on the local ``z``."""

    radius: float
    length: float
    kind = CAPSULE

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _size("Capsule", "radius", self.radius))
        object.__setattr__(self, "length", _size("Capsule", "length", self.length, zero=True))

    @property
    def half_length(self) -> float:
        """Half the core segment's length [m]."""
        return 0.5 * self.length


@dataclass(frozen=True)
class Cylinder:
    """A cylinder of ``radius`` [m] > 0 and height ``length`` [m] > 0 along the local ``z``."""

    radius: float
    length: float
    kind = CYLINDER

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _size("Cylinder", "radius", self.radius))
        object.__setattr__(self, "length", _size("Cylinder", "length", self.length))

    @property
    def half_length(self) -> float:
        """Half the height [m]."""
        return 0.5 * self.length


@dataclass(frozen=True)
class Box:
    """A box of full edge lengths ``size`` (3,) [m], each > 0, centred."""

    size: tuple[float, float, float]
    kind = BOX

    def __post_init__(self) -> None:
        vals = tuple(np.ravel(np.asarray(self.size, dtype=object)))
        if len(vals) != 3:
            raise GeometryError(f"Box: size must be 3 edge lengths [m], got {self.size!r}")
        sized = tuple(_size("Box", f"size[{i}]", v) for i, v in enumerate(vals))
        object.__setattr__(self, "size", sized)

    @property
    def half_extents(self) -> np.ndarray:
        """Half the edge lengths (3,) [m]."""
        return 0.5 * np.array(self.size)


@dataclass(frozen=True)
class Plane:
    """The half-space ``z ≤ 0`` of its frame (obstacles only)."""

    kind = PLANE


Shape = Sphere | Capsule | Cylinder | Box | Plane


def make_shape(kind: str, **params: object) -> Shape:
    """A shape by name (:data:`SHAPES`) and its parameters, e.g. ``make_shape("capsule",
    radius=0.05, length=0.3)``; an unknown name raises :class:`GeometryError` listing them."""
    table = {"sphere": Sphere, "capsule": Capsule, "cylinder": Cylinder, "box": Box}
    if kind == "plane":
        if params:
            raise GeometryError(f"plane takes no parameters, got {sorted(params)}")
        return Plane()
    if kind not in table:
        raise GeometryError(f"unknown shape {kind!r}; valid shapes: {list(SHAPES)}")
    try:
        return table[kind](**params)
    except TypeError as exc:
        raise GeometryError(f"{kind}: {exc}") from None


def check_pose(where: str, pose: object) -> np.ndarray:
    """A finite rigid (4, 4) transform, or a :class:`GeometryError` naming ``where``."""
    try:
        arr = np.array(pose, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError(f"{where}: pose must be a 4x4 rigid transform, got {pose!r}") from None
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise GeometryError(f"{where}: pose must be a finite 4x4 transform, got shape {arr.shape}")
    r = arr[:3, :3]
    if not (np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.linalg.det(r) > 0.0) or not (
        np.allclose(arr[3], [0.0, 0.0, 0.0, 1.0])
    ):
        raise GeometryError(f"{where}: pose must be rigid (orthonormal rotation, last row 0 0 0 1)")
    return arr


def translation(x: float, y: float, z: float) -> np.ndarray:
    """The (4, 4) transform of a translation [m]."""
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def segment_pose(a: object, b: object) -> tuple[np.ndarray, float]:
    """The pose whose local ``z`` runs from ``a`` to ``b`` (3,) [m], centred between them, and
    the segment's length [m]: place a capsule or cylinder between two points."""
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    axis = pb - pa
    length = float(np.linalg.norm(axis))
    t = np.eye(4)
    t[:3, 3] = 0.5 * (pa + pb)
    if length > 0.0:
        z = axis / length
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        t[:3, 0], t[:3, 1], t[:3, 2] = x, np.cross(z, x), z
    return t, length


def shape_arrays(shapes: list[Shape]) -> dict[str, np.ndarray]:
    """``kind`` (k,) int64, ``radius``, ``half`` (k,) [m] (half the core length) and ``ext``
    (k, 3) [m] (a box's half extents) of ``shapes``: the kernels' view of them."""
    k = len(shapes)
    kind = np.array([s.kind for s in shapes], dtype=np.int64).reshape(k)
    radius = np.array([getattr(s, "radius", 0.0) for s in shapes], dtype=float).reshape(k)
    half = np.array([getattr(s, "half_length", 0.0) for s in shapes], dtype=float).reshape(k)
    ext = np.zeros((k, 3))
    for i, s in enumerate(shapes):
        if isinstance(s, Box):
            ext[i] = s.half_extents
    return {"kind": kind, "radius": radius, "half": half, "ext": ext}
