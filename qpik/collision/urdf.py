r"""Collision geometry of a URDF chain, from the file's ``<collision>`` elements.

:func:`urdf_links` maps every link of the file to a body of the chain
(:mod:`qpik.robots.frames`): the base link and the links fixed to it are body 0, the child of
moving joint ``i`` is body ``i``, a link after fixed joints lies on its parent's body at the
product of their ``<origin>`` transforms. A link off the base–tip path (a gripper finger on its
own joint) is placed rigidly at its joints' zero position on the body it branches from.

:func:`urdf_geometry` reads each link's ``<collision>`` elements: ``<sphere>``, ``<box>`` and
``<cylinder>`` as given (their ``<origin>`` in the link frame), and a ``<mesh>`` as its
**bounding capsule** (:func:`qpik.collision.mesh.bounding_capsule`: it contains every vertex of
the scaled mesh, so distances are conservative; the excess over the mesh is reported by
:func:`qpik.collision.mesh.capsule_excess`).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .geometry import Collider, RobotGeometry
from .shapes import Box, Cylinder, GeometryError, Sphere
from .urdf_links import load_model, origin, urdf_links


def urdf_geometry(robot: Any, *, mesh: str = "capsule") -> RobotGeometry:
    """The colliders of a :class:`~qpik.robots.UrdfRobot` read from its file (module doc).

    Parameters
    ----------
    robot : UrdfRobot
        Read from a file (``robot.source``), not a string.
    mesh : {"capsule", "skip"}
        A ``<mesh>`` as its bounding capsule, or left out.

    Raises
    ------
    GeometryError
        A bad primitive (naming the link), an unreadable mesh, an unknown ``mesh`` mode.
    """
    if mesh not in ("capsule", "skip"):
        raise GeometryError(f"mesh must be 'capsule' or 'skip', got {mesh!r}")
    if getattr(robot, "source", "<string>") == "<string>":
        raise GeometryError("urdf_geometry needs a robot read from a file (from_urdf)")
    model = load_model(robot)
    links = urdf_links(robot, model)
    base_dir = os.path.dirname(robot.source)
    out = []
    for link in model.links:
        if link.name not in links:
            continue
        body, offset = links[link.name]
        for k, col in enumerate(link.collisions):
            where = f"link {link.name!r} <collision> {k}"
            shape, pose = _shape(col.geometry, where, base_dir, mesh)
            if shape is not None:
                out.append(Collider(link.name, body, shape, offset @ origin(col) @ pose))
    return RobotGeometry(robot, out, links)


def _shape(geom: Any, where: str, base_dir: str, mesh: str) -> tuple[Any, np.ndarray]:
    eye = np.eye(4)
    try:
        if geom.sphere is not None:
            return Sphere(geom.sphere.radius), eye
        if geom.box is not None:
            return Box(tuple(geom.box.size)), eye
        if geom.cylinder is not None:
            return Cylinder(geom.cylinder.radius, geom.cylinder.length), eye
    except GeometryError as exc:
        raise GeometryError(f"{where}: {exc}") from None
    if geom.mesh is not None:
        if mesh == "skip":
            return None, eye
        from .mesh import bounding_capsule, load_vertices

        vertices = load_vertices(geom.mesh.filename, geom.mesh.scale, base_dir, where)
        return bounding_capsule(vertices)
    raise GeometryError(f"{where}: unknown geometry; valid: sphere, box, cylinder, mesh")
