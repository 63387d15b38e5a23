"""The experiment's own distance check: pinocchio's forward kinematics of the URDF and coal's
signed distances, independent of qpik's frames and distance code.

:class:`Checker` places every collider at ``oMf[link] · X`` (``X`` the shape's pose in its
link's frame) from pinocchio and each obstacle at its pose, and returns every pair's signed
distance [m] (``distances``, the limit's pair order) or the smallest (``min_distance``), from
coal's GJK/EPA or its closed forms.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpik.collision.shapes import BOX, CAPSULE, CYLINDER, SPHERE


def coal_shape(shape: Any) -> Any:
    """The coal geometry of a qpik shape (same frame conventions)."""
    import coal

    kind = shape.kind
    if kind == SPHERE:
        return coal.Sphere(shape.radius)
    if kind == CAPSULE:
        return coal.Capsule(shape.radius, shape.length)
    if kind == CYLINDER:
        return coal.Cylinder(shape.radius, shape.length)
    if kind == BOX:
        return coal.Box(*shape.size)
    return coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)


class Checker:
    """Pinocchio + coal distance of a limit's pairs (module doc)."""

    def __init__(self, urdf: str, limit: Any) -> None:
        import coal
        import pinocchio as pin

        self.pin, self.coal = pin, coal
        self.model = pin.buildModelFromUrdf(urdf)
        self.data = self.model.createData()
        geom = limit.geometry
        self.frames, self.local, self.shapes = [], [], []
        for c in geom.colliders:
            _, link_offset = geom.links[c.link]
            self.frames.append(self.model.getFrameId(c.link))
            self.local.append(np.linalg.inv(link_offset) @ c.offset)  # shape in the link frame
            self.shapes.append(coal_shape(c.shape))
        self.obs_shapes = [coal_shape(o.shape) for o in limit.obstacles]
        self.limit = limit
        self.req = coal.DistanceRequest()

    def _tf(self, t: np.ndarray) -> Any:
        return self.coal.Transform3s(np.ascontiguousarray(t[:3, :3]), t[:3, 3].copy())

    def distances(self, q: np.ndarray) -> np.ndarray:
        """Every pair's signed distance [m] at ``q`` (self pairs, then obstacle pairs, as the
        limit orders them; obstacles where they are)."""
        pin, coal = self.pin, self.coal
        qp = np.zeros(self.model.nq)
        qp[: q.shape[0]] = q
        pin.framesForwardKinematics(self.model, self.data, qp)
        tf = [
            self._tf(self.data.oMf[f].homogeneous @ x)
            for f, x in zip(self.frames, self.local, strict=True)
        ]
        out = []
        for i, j in self.limit.self_pairs:
            res = coal.DistanceResult()
            out.append(coal.distance(self.shapes[i], tf[i], self.shapes[j], tf[j], self.req, res))
        obs = self.limit.obstacles
        otf = [self._tf(o.pose) for o in obs]
        for i, k in self.limit.obstacle_pairs:
            res = coal.DistanceResult()
            out.append(
                coal.distance(self.shapes[i], tf[i], self.obs_shapes[k], otf[k], self.req, res)
            )
        return np.array(out, dtype=float)

    def min_distance(self, q: np.ndarray) -> float:
        """The smallest signed distance [m] over the pairs at ``q`` (obstacles where they are)."""
        return float(np.min(self.distances(q), initial=np.inf))
