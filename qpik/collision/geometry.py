r"""A robot's collision geometry: shapes attached to its links, placed at one ``q``.

A :class:`Collider` is one shape on one link: the link's name, its **body** (the rigid body of
the chain it moves with, :mod:`qpik.robots.frames`: 0 the base, ``i`` after joint ``i``) and
the shape's pose in that body's frame. :class:`RobotGeometry` holds a robot's colliders:

* set by hand (:meth:`RobotGeometry.from_links`): a DH chain's links are named
  ``"link0" .. "linkN"`` (link ``i`` is body ``i``, DH frame ``i``; integers work too); a URDF
  chain's links by their URDF names (:func:`qpik.collision.urdf.urdf_links`);
* read from a URDF's ``<collision>`` elements (:func:`qpik.collision.urdf.urdf_geometry`);
* read from MJCF geoms (:func:`qpik.collision.mjcf.mjcf_geometry`).

:meth:`RobotGeometry.place` gives the world pose of every collider at ``q``, with the
frames (joint axes and points) the witness-point Jacobians need.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..robots.frames import LinkFrames
from .shapes import PLANE, Capsule, GeometryError, Shape, Sphere, check_pose, segment_pose

Attachment = Shape | tuple[Shape, object]


@dataclass(frozen=True)
class Collider:
    """One shape on one link: ``link`` name, ``body`` index, ``shape``, ``offset`` (4, 4) its
    pose in the body's frame [m]."""

    link: str
    body: int
    shape: Shape
    offset: np.ndarray


@dataclass(frozen=True)
class Placed:
    """The colliders at one ``q``: ``poses`` (k, 4, 4) world poses, ``frames`` the chain's."""

    poses: np.ndarray
    frames: LinkFrames


def dh_links(n: int) -> dict[str, tuple[int, np.ndarray]]:
    """The links of a chain without link names: ``"link{i}"`` is body ``i`` (identity offset)."""
    return {f"link{i}": (i, np.eye(4)) for i in range(n + 1)}


def robot_links(robot: Any) -> dict[str, tuple[int, np.ndarray]]:
    """``{link name: (body, offset (4, 4))}`` of ``robot``: a URDF chain's links from its file
    (:func:`qpik.collision.urdf.urdf_links`), else :func:`dh_links`."""
    if getattr(robot, "tip_link", None) is not None and getattr(robot, "source", "") not in (
        "",
        "<string>",
    ):
        from .urdf_links import urdf_links

        return urdf_links(robot)
    return dh_links(robot.n)


class RobotGeometry:
    """The colliders of a robot (module doc).

    Parameters
    ----------
    robot : DHChain or TreeChain
        Any chain with ``n`` and ``body_frames(q)``.
    colliders : sequence of Collider
    links : dict, optional
        ``{name: (body, offset)}`` of every link, also those without shapes (default:
        :func:`robot_links`): the names pairs may use.
    """

    def __init__(
        self,
        robot: Any,
        colliders: Sequence[Collider],
        links: Mapping[str, tuple[int, np.ndarray]] | None = None,
    ) -> None:
        if not callable(getattr(robot, "body_frames", None)):
            raise GeometryError(
                f"robot {type(robot).__name__} has no body_frames(q); collision geometry needs "
                "a DHChain or a TreeChain (URDF)"
            )
        self.robot = robot
        self.links = dict(robot_links(robot) if links is None else links)
        for c in colliders:
            if c.shape.kind == PLANE:
                raise GeometryError(f"link {c.link!r}: a plane is an obstacle shape, not a link's")
            if c.link not in self.links:
                raise GeometryError(
                    f"link {c.link!r} is not a link of robot {robot.name!r}; its links: "
                    f"{sorted(self.links)}"
                )
        self.colliders: tuple[Collider, ...] = tuple(colliders)
        self._bodies = np.array([c.body for c in self.colliders], dtype=np.int64)
        self._offsets = np.array([c.offset for c in self.colliders]).reshape(-1, 4, 4)

    def __len__(self) -> int:
        return len(self.colliders)

    def __repr__(self) -> str:
        return f"RobotGeometry(robot={self.robot.name!r}, colliders={len(self)})"

    @classmethod
    def from_links(
        cls,
        robot: Any,
        shapes: Mapping[str | int, Attachment | Iterable[Attachment]],
        links: Mapping[str, tuple[int, np.ndarray]] | None = None,
    ) -> RobotGeometry:
        """Colliders set by hand: ``{link: shape or (shape, pose) or a list of them}``, the pose
        (4, 4) in the link's frame (default identity); an int key ``i`` is ``"link{i}"``."""
        table = dict(robot_links(robot) if links is None else links)
        out = []
        for key, value in shapes.items():
            name = f"link{key}" if isinstance(key, (int, np.integer)) else str(key)
            if name not in table:
                raise GeometryError(
                    f"link {name!r} is not a link of robot {robot.name!r}; its links: "
                    f"{sorted(table)}"
                )
            body, offset = table[name]
            items = value if isinstance(value, (list, tuple)) and not _is_pair(value) else [value]
            for j, item in enumerate(items):
                shape, pose = item if isinstance(item, tuple) else (item, np.eye(4))
                if not hasattr(shape, "kind"):
                    raise GeometryError(
                        f"link {name!r} shape {j}: unknown shape {type(shape).__name__}; valid: "
                        "Sphere, Capsule, Cylinder, Box"
                    )
                pose = check_pose(f"link {name!r} shape {j}", pose)
                out.append(Collider(name, int(body), shape, offset @ pose))
        return cls(robot, out, table)

    @classmethod
    def capsule_chain(
        cls, robot: Any, radius: float | Sequence[float], *, tip: bool = True
    ) -> RobotGeometry:
        """One capsule per moving body ``i = 1 .. n``, from a point of joint ``i``'s axis to
        one of joint ``i + 1``'s (at ``q = 0``; to the tip for body ``n`` when ``tip``), of
        ``radius`` [m] (one value, or ``n`` values): a quick model of a chain without
        collision geometry.
        Bodies whose segment is shorter than the radius get a sphere."""
        n = robot.n
        radii = np.broadcast_to(np.asarray(radius, dtype=float), (n,))
        frames = robot.body_frames(np.zeros(n))
        ends = [*frames.points[1:], robot.pose(np.zeros(n))[:3, 3]]
        table = robot_links(robot)
        names = {
            body: name
            for name, (body, off) in reversed(table.items())
            if np.allclose(off, np.eye(4))
        }
        shapes: dict[str | int, Any] = {}
        for i in range(1, n + 1):
            if i == n and not tip:
                break
            pose = frames.poses[i]
            a, b = frames.points[i - 1], ends[i - 1]  # joints i and i + 1: both fixed on body i
            inv = np.linalg.inv(pose)
            la, lb = (inv @ np.append(a, 1.0))[:3], (inv @ np.append(b, 1.0))[:3]
            seg, length = segment_pose(la, lb)
            shape = Capsule(radii[i - 1], length) if length > radii[i - 1] else Sphere(radii[i - 1])
            if length <= radii[i - 1]:
                seg = np.eye(4)
            shapes[names[i]] = (shape, seg)
        return cls.from_links(robot, shapes, table)

    def link_names(self) -> list[str]:
        """The names of the links that carry a shape, in collider order (unique)."""
        return list(dict.fromkeys(c.link for c in self.colliders))

    def place(self, q: object) -> Placed:
        """World poses of every collider at ``q`` and the chain's frames."""
        frames = self.robot.body_frames(q)
        poses = frames.poses[self._bodies] @ self._offsets if len(self) else np.zeros((0, 4, 4))
        return Placed(poses, frames)


def _is_pair(value: object) -> bool:
    return isinstance(value, tuple) and len(value) == 2 and hasattr(value[0], "kind")
