r"""Collision geometry of a MuJoCo robot, from its model's geoms.

:func:`mjcf_links` maps every MuJoCo body of the robot (the subtree of the body its first
controlled joint's body hangs from, the world body excluded) to a body of the chain
(:meth:`qpik.robots.MujocoRobot.body_frames`): the deepest controlled joint on the body's path
from the world gives its index (0 when none), its offset is its frame in that body's frame at
``qpos0``. A body moved only by joints the robot does not control (a gripper finger) is placed
rigidly at their ``qpos0``.

:func:`mjcf_geometry` reads each geom of those bodies (``geom_size`` is MuJoCo's):

* ``sphere`` (radius), ``capsule`` (radius, half length: ``Capsule(r, 2 h)``), ``cylinder``
  (radius, half height: ``Cylinder(r, 2 h)``), ``box`` (half sizes: ``Box(2 s)``) as given, at
  the geom's pose in its body;
* ``ellipsoid``: its **bounding sphere** (radius the largest semi-axis), or an error;
* ``mesh``: its **bounding capsule** (:func:`qpik.collision.mesh.bounding_capsule` of the
  compiled mesh's vertices, in the geom's frame), or left out, or an error;
* ``plane``, ``hfield`` and ``sdf`` on the robot: a :class:`GeometryError` naming the geom
  (an obstacle plane is an :class:`~qpik.collision.Obstacle`).

Bounds are conservative: every distance to them is at most the geom's. Geoms can be chosen by
``contype``/``conaffinity`` (``collide_only``, default: only geoms that collide with
something) so that visual-only geoms stay out.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..robots.mjcf_source import import_mujoco
from .geometry import Collider, RobotGeometry
from .shapes import Box, Capsule, Cylinder, GeometryError, Sphere

MESH_MODES = ("capsule", "skip", "error")
ELLIPSOID_MODES = ("sphere", "error")


def _pose(pos: np.ndarray, mat: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = np.asarray(mat).reshape(3, 3), pos
    return t


def _robot_bodies(model: Any, robot: Any) -> tuple[list[int], list[int]]:
    """The MuJoCo body of each chain body ``0 .. n`` and every robot body id."""
    first = int(model.jnt_bodyid[robot.chain.jnt[0]])
    root = int(model.body_parentid[first])
    chain = [root] + [int(model.jnt_bodyid[j]) for j in robot.chain.jnt]
    members = [b for b in range(1, model.nbody) if _descends(model, b, root)]
    return chain, members


def _descends(model: Any, body: int, root: int) -> bool:
    while body != root:
        if body == 0:
            return False
        body = int(model.body_parentid[body])
    return True


def mjcf_links(robot: Any) -> dict[str, tuple[int, np.ndarray]]:
    """``{MuJoCo body name: (chain body, offset (4, 4))}`` for every body of ``robot``
    (module doc); an unnamed body is ``"body{id}"``."""
    mj = import_mujoco()
    model = robot.model
    data = mj.MjData(model)
    mj.mj_kinematics(model, data)  # at qpos0
    chain, members = _robot_bodies(model, robot)
    out: dict[str, tuple[int, np.ndarray]] = {}
    for b in [chain[0], *members]:
        index, walk = 0, b
        while walk != 0:
            if walk in chain[1:]:
                index = max(i for i, c in enumerate(chain) if c == walk)
                break
            walk = int(model.body_parentid[walk])
        frame = _pose(data.xpos[chain[index]], data.xmat[chain[index]])
        here = _pose(data.xpos[b], data.xmat[b])
        out[model.body(b).name or f"body{b}"] = (index, np.linalg.solve(frame, here))
    return out


def mjcf_geometry(
    robot: Any, *, mesh: str = "capsule", ellipsoid: str = "sphere", collide_only: bool = True
) -> RobotGeometry:
    """The colliders of a :class:`~qpik.robots.MujocoRobot` read from its geoms (module doc).

    Parameters
    ----------
    robot : MujocoRobot
        Its joints listed from the world to the site.
    mesh : {"capsule", "skip", "error"}
        A mesh geom as its bounding capsule, left out, or a :class:`GeometryError`.
    ellipsoid : {"sphere", "error"}
        An ellipsoid geom as its bounding sphere, or a :class:`GeometryError`.
    collide_only : bool
        Only geoms with ``contype`` or ``conaffinity`` set (default); ``False``: every geom.

    Raises
    ------
    GeometryError
        A geom kind that has no collision shape (naming the geom and its body), a bad size,
        an unknown mode.
    """
    if mesh not in MESH_MODES:
        raise GeometryError(f"mesh={mesh!r} is invalid; valid: {list(MESH_MODES)}")
    if ellipsoid not in ELLIPSOID_MODES:
        raise GeometryError(f"ellipsoid={ellipsoid!r} is invalid; valid: {list(ELLIPSOID_MODES)}")
    mj = import_mujoco()
    model = robot.model
    data = mj.MjData(model)
    mj.mj_kinematics(model, data)  # at qpos0
    links = mjcf_links(robot)
    _chain, members = _robot_bodies(model, robot)
    out = []
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        if body not in members:
            continue
        if collide_only and not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        link = model.body(body).name or f"body{body}"
        where = f"geom {model.geom(g).name or g!r} of body {link!r}"
        shape, local = _shape(mj, model, g, where, mesh, ellipsoid)
        if shape is None:
            continue
        index, offset = links[link]
        in_body = np.linalg.solve(
            _pose(data.xpos[body], data.xmat[body]), _pose(data.geom_xpos[g], data.geom_xmat[g])
        )
        out.append(Collider(link, index, shape, offset @ in_body @ local))
    return RobotGeometry(robot, out, links)


def _shape(
    mj: Any, model: Any, g: int, where: str, mesh: str, ellipsoid: str
) -> tuple[Any, np.ndarray]:
    kind = mj.mjtGeom(int(model.geom_type[g]))
    size = model.geom_size[g]
    eye = np.eye(4)
    geom = mj.mjtGeom
    try:
        if kind == geom.mjGEOM_SPHERE:
            return Sphere(size[0]), eye
        if kind == geom.mjGEOM_CAPSULE:
            return Capsule(size[0], 2.0 * size[1]), eye
        if kind == geom.mjGEOM_CYLINDER:
            return Cylinder(size[0], 2.0 * size[1]), eye
        if kind == geom.mjGEOM_BOX:
            return Box(tuple(2.0 * size)), eye
        if kind == geom.mjGEOM_ELLIPSOID and ellipsoid == "sphere":
            return Sphere(float(np.max(size))), eye
    except GeometryError as exc:
        raise GeometryError(f"{where}: {exc}") from None
    if kind == geom.mjGEOM_MESH and mesh != "error":
        if mesh == "skip":
            return None, eye
        from .mesh import bounding_capsule

        m = int(model.geom_dataid[g])
        start, count = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
        return bounding_capsule(np.asarray(model.mesh_vert[start : start + count], dtype=float))
    valid = "sphere, capsule, cylinder, box, ellipsoid (ellipsoid='sphere'), mesh (mesh='capsule')"
    raise GeometryError(
        f"{where}: a {kind.name.removeprefix('mjGEOM_').lower()} geom has no collision shape "
        f"here; valid: {valid}"
    )
