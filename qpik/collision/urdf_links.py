"""The links of a URDF chain as bodies of the chain (:mod:`qpik.robots.frames`), read from its
file: see :func:`urdf_links`."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..robots.urdf import MOVING, UrdfError


def load_model(robot: Any) -> Any:
    """The parsed ``yourdfpy`` robot of ``robot.source`` (no meshes loaded)."""
    try:
        import yourdfpy
    except ImportError as exc:  # pragma: no cover - a UrdfRobot was read with it
        raise UrdfError("reading URDF collision geometry needs yourdfpy (qpik[urdf])") from exc
    try:
        return yourdfpy.URDF.load(
            robot.source, build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        ).robot
    except Exception as exc:  # the file was readable when the robot was built
        raise UrdfError(f"could not re-read URDF {robot.source}: {exc}") from exc


def origin(x: Any) -> np.ndarray:
    """The ``<origin>`` (4, 4) of a joint or collision element (identity if absent)."""
    return np.eye(4) if x.origin is None else np.asarray(x.origin, dtype=float)


def urdf_links(robot: Any, model: Any = None) -> dict[str, tuple[int, np.ndarray]]:
    """``{link name: (body, offset (4, 4))}`` for every link of ``robot``'s URDF reachable
    from its base link (module doc); ``model`` a parsed ``yourdfpy`` robot (default: read
    ``robot.source``)."""
    model = load_model(robot) if model is None else model
    children: dict[str, list[Any]] = {}
    parent: dict[str, Any] = {}
    for joint in model.joints:
        children.setdefault(joint.parent, []).append(joint)
        parent[joint.child] = joint
    on_path = set()
    link = robot.tip_link
    while link != robot.base_link:
        on_path.add(link)
        link = parent[link].parent
    moving = {name: i + 1 for i, name in enumerate(robot.joint_names)}
    out: dict[str, tuple[int, np.ndarray]] = {robot.base_link: (0, np.eye(4))}
    stack = [robot.base_link]
    while stack:
        link = stack.pop()
        body, offset = out[link]
        for joint in children.get(link, []):
            if joint.child in out:
                continue
            if joint.name in moving and joint.child in on_path:
                out[joint.child] = (moving[joint.name], np.eye(4))
            elif joint.type == "fixed" or joint.type in MOVING:  # off-path joints held at 0
                out[joint.child] = (body, offset @ origin(joint))
            else:
                continue
            stack.append(joint.child)
    return out
