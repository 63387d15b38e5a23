"""The MJCF of a URDF tree chain with its collision shapes and the scene's obstacles, and mink's
closed loop on it (``CollisionAvoidanceLimit``), for :mod:`experiments.collision_scenes`.

:func:`scene_mjcf` writes one nested body per moving joint at the fixed transform ``M_{i-1}``
(``pos``/``quat``) with a hinge or slide ``joint{i}`` along the joint's axis, so ``qpos = q``
and MuJoCo's body frames are the bodies of :mod:`qpik.robots.frames`; each collider is a geom
of its body at its offset, the site ``ee`` is the tip (``M_n``). Obstacles are mocap bodies
(a plane is a world geom). Geoms collide (``contype = conaffinity = 1``) so that mink keeps
their pairs.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from qpik.collision.shapes import BOX, CAPSULE, CYLINDER, PLANE, SPHERE


def _fmt(values: Any) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.ravel(values))


def _pose(t: np.ndarray) -> dict[str, str]:
    quat = Rotation.from_matrix(t[:3, :3]).as_quat()  # x y z w
    return {"pos": _fmt(t[:3, 3]), "quat": _fmt([quat[3], *quat[:3]])}


def _geom(parent: ET.Element, name: str, shape: Any, pose: np.ndarray) -> None:
    kind = shape.kind
    attrs = {"name": name, **_pose(pose), "contype": "1", "conaffinity": "1"}
    if kind == SPHERE:
        attrs |= {"type": "sphere", "size": _fmt([shape.radius])}
    elif kind == CAPSULE:
        attrs |= {"type": "capsule", "size": _fmt([shape.radius, shape.half_length])}
    elif kind == CYLINDER:
        attrs |= {"type": "cylinder", "size": _fmt([shape.radius, shape.half_length])}
    elif kind == BOX:
        attrs |= {"type": "box", "size": _fmt(shape.half_extents)}
    elif kind == PLANE:
        attrs |= {"type": "plane", "size": "0 0 1"}
    ET.SubElement(parent, "geom", **attrs)


def scene_mjcf(robot: Any, geometry: Any, obstacles: list[Any]) -> tuple[str, list[str], list[str]]:
    """The MJCF (module doc), the robot's geom names (collider order) and the obstacles'."""
    root = ET.Element("mujoco", model="collision_scene")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep="0.001", gravity="0 0 0")
    world = ET.SubElement(root, "worldbody")
    fixed, axis, prismatic, lim = robot.fixed, robot.axis, robot.prismatic, robot.limits
    names = [f"c{k}_{c.link}" for k, c in enumerate(geometry.colliders)]
    by_body: dict[int, list[int]] = {}
    for k, c in enumerate(geometry.colliders):
        by_body.setdefault(c.body, []).append(k)
    bodies = [world]
    for i in range(robot.n):
        body = ET.SubElement(bodies[-1], "body", name=f"body{i + 1}", **_pose(fixed[i]))
        joint = {"name": f"joint{i + 1}", "type": "slide" if prismatic[i] else "hinge"}
        joint |= {"axis": _fmt(axis[i]), "pos": "0 0 0"}
        if np.isfinite(lim.q_min[i]) and np.isfinite(lim.q_max[i]):
            joint["range"] = _fmt([lim.q_min[i], lim.q_max[i]])
        ET.SubElement(body, "joint", **joint)
        ET.SubElement(body, "inertial", pos="0 0 0", mass="1", diaginertia="0.01 0.01 0.01")
        bodies.append(body)
    for b, ks in by_body.items():
        for k in ks:
            c = geometry.colliders[k]
            _geom(bodies[b], names[k], c.shape, c.offset)
    ET.SubElement(bodies[-1], "site", name="ee", size="0.01", **_pose(fixed[robot.n]))
    obs_names = []
    for m, ob in enumerate(obstacles):
        name = f"ob{m}_{ob.name}"
        obs_names.append(name)
        if ob.shape.kind == PLANE:
            _geom(world, name, ob.shape, ob.pose)
        else:
            mocap = ET.SubElement(world, "body", name=f"mocap{m}", mocap="true", **_pose(ob.pose))
            _geom(mocap, name, ob.shape, np.eye(4))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode"), names, obs_names


class MinkLoop:
    """mink's step on a scene: ``FrameTask`` (pose, cost 1, gain ``K dt``) and ``PostureTask``
    toward the start (cost 1e-3), ``ConfigurationLimit``, ``VelocityLimit`` and
    ``CollisionAvoidanceLimit`` on the
    same pairs as qpik's limit, daqp."""

    def __init__(
        self, robot: Any, limit: Any, target: np.ndarray, q0: np.ndarray, gain: float, dt: float
    ) -> None:
        import mink
        import mujoco

        self.mink, self.mujoco = mink, mujoco
        xml, names, obs_names = scene_mjcf(robot, limit.geometry, list(limit.obstacles))
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.config = mink.Configuration(self.model)
        self.mocap = [
            (m, self.model.body(f"mocap{m}").mocapid[0])
            for m, ob in enumerate(limit.obstacles)
            if ob.shape.kind != 4
        ]
        pairs = [([names[i]], [names[j]]) for i, j in limit.self_pairs]
        pairs += [([names[i]], [obs_names[k]]) for i, k in limit.obstacle_pairs]
        joints = {f"joint{i + 1}": float(v) for i, v in enumerate(robot.limits.v_max)}
        self.limits = [
            mink.ConfigurationLimit(self.model),
            mink.VelocityLimit(self.model, joints),
            mink.CollisionAvoidanceLimit(
                self.model,
                pairs,
                minimum_distance_from_collisions=limit.d_min,
                collision_detection_distance=limit.d_influence,
            ),
        ]
        # mink's task gain is per step: K dt gives qpik's task velocity K e
        self.frame = mink.FrameTask(
            "ee", "site", position_cost=1.0, orientation_cost=1.0, gain=gain * dt
        )
        self.frame.set_target(mink.SE3.from_matrix(target))
        self.posture = mink.PostureTask(self.model, cost=1e-3, gain=gain * dt)
        self.posture.set_target(q0)
        self.obstacles = limit.obstacles

    def step(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, bool]:
        """``(v, solved)``: mink's velocity at ``q`` with the obstacles where they are now; an
        infeasible QP (``NoSolutionFound``) holds the arm (``v = 0``)."""
        data = self.config.data
        for m, mid in self.mocap:
            pose = self.obstacles[m].pose
            data.mocap_pos[mid] = pose[:3, 3]
            quat = Rotation.from_matrix(pose[:3, :3]).as_quat()
            data.mocap_quat[mid] = [quat[3], *quat[:3]]
        self.config.update(q)
        try:
            v = self.mink.solve_ik(self.config, [self.frame, self.posture], dt, "daqp",
                                   limits=self.limits)  # fmt: skip
        except self.mink.NoSolutionFound:
            return np.zeros_like(q), False
        if not np.all(np.isfinite(v)):
            return np.zeros_like(q), False
        return np.asarray(v, dtype=float), True
