"""Collision geometry: primitives, robot colliders, obstacles and signed distances.

The rows that keep them apart are :class:`qpik.limits.CollisionLimit`; the math is
``docs/design.md`` §13.
"""

from .distance import Contact, distance
from .geometry import Collider, RobotGeometry
from .mjcf import mjcf_geometry
from .obstacles import Obstacle
from .shapes import (
    Box,
    Capsule,
    Cylinder,
    GeometryError,
    Plane,
    Sphere,
    make_shape,
    segment_pose,
    translation,
)
from .urdf import urdf_geometry

__all__ = [
    "Box",
    "Capsule",
    "Collider",
    "Contact",
    "Cylinder",
    "GeometryError",
    "Obstacle",
    "Plane",
    "RobotGeometry",
    "Sphere",
    "distance",
    "make_shape",
    "mjcf_geometry",
    "segment_pose",
    "translation",
    "urdf_geometry",
]
