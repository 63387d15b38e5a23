r"""Signed distance, normal and witness points of two placed shapes.

:func:`distance` returns a :class:`Contact`: ``d`` [m] (negative when the shapes overlap: minus
the penetration depth), the unit normal ``n`` from shape ``a`` to shape ``b``, and the witness
points ``pa`` on ``a`` and ``pb`` on ``b`` with ``pb − pa = d n``.

Closed forms (exact to rounding):

* sphere and capsule, any pair: the closest points of the two core segments (a sphere's is a
  point), ``d = ‖c_b − c_a‖ − r_a − r_b`` (Ericson, *Real-Time Collision Detection*, 5.1.9);
* box – sphere: the closest point of the box to the centre; from inside, the nearest face;
* plane – any: the support point of the shape along the plane's normal, ``d`` its height.

Other pairs (box – capsule, box – box, cylinder – non-plane) are computed by ``coal``
(the GJK/EPA of the library pinocchio uses; the ``qpik[collision]`` extra).

The rate of ``d`` when the shapes move rigidly, with witness-point velocities ``ṗ_a, ṗ_b``, is
``ḋ = nᵀ(ṗ_b − ṗ_a)`` (for ``d ≠ 0``: the witness points' own motion along the surfaces is
tangent to ``n``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from ..errors import MissingDependencyError
from .shapes import BOX, CAPSULE, CYLINDER, PLANE, SPHERE, Box, Capsule, Cylinder, Shape, Sphere

#: the shapes with a core segment and a radius (the ``.kind`` dispatch says which one it is)
Round = Sphere | Capsule

_ROUND = (SPHERE, CAPSULE)
_EPS = 1e-12  # [m], below this two core points coincide and the normal is chosen


@dataclass(frozen=True)
class Contact:
    """``d`` [m], unit normal ``n`` (3,) from ``a`` to ``b``, witness points ``pa``, ``pb``
    (3,) [m] (world)."""

    d: float
    n: np.ndarray
    pa: np.ndarray
    pb: np.ndarray

    def swapped(self) -> Contact:
        """The same contact seen from ``b``."""
        return Contact(self.d, -self.n, self.pb, self.pa)


def core_segment(shape: Shape, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The end points (3,), (3,) [m] of a sphere's or capsule's core segment in the world."""
    h = cast(Round, shape).half_length
    z, c = pose[:3, 2], pose[:3, 3]
    return c - h * z, c + h * z


def closest_segment_points(
    p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The closest points of segments ``[p1, q1]`` and ``[p2, q2]`` (Ericson 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    if a <= _EPS**2 and e <= _EPS**2:
        return p1.copy(), p2.copy()
    if a <= _EPS**2:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = float(d1 @ r)
        if e <= _EPS**2:
            s, t = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = float(d1 @ d2)
            denom = a * e - b * b
            s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > 0.0 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = min(max(-c / a, 0.0), 1.0), 0.0
            elif t > 1.0:
                s, t = min(max((b - c) / a, 0.0), 1.0), 1.0
    return p1 + s * d1, p2 + t * d2


def _any_normal(hint: np.ndarray) -> np.ndarray:
    """A unit vector orthogonal to ``hint`` (or ``z`` when ``hint`` is 0): the normal of two
    coinciding core points, where every direction is a valid one."""
    if float(hint @ hint) < 1e-24:
        return np.array([0.0, 0.0, 1.0])
    h = hint / np.linalg.norm(hint)
    other = np.array([1.0, 0.0, 0.0]) if abs(h[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    v = np.cross(h, other)
    return v / np.linalg.norm(v)


def _round_round(sa: Shape, ta: np.ndarray, sb: Shape, tb: np.ndarray) -> Contact:
    a0, a1 = core_segment(sa, ta)
    b0, b1 = core_segment(sb, tb)
    ca, cb = closest_segment_points(a0, a1, b0, b1)
    delta = cb - ca
    dist = float(np.linalg.norm(delta))
    n = delta / dist if dist > _EPS else _any_normal(a1 - a0)
    ra, rb = cast(Round, sa).radius, cast(Round, sb).radius
    return Contact(dist - ra - rb, n, ca + ra * n, cb - rb * n)


def _box_sphere(box: Shape, tb: np.ndarray, sphere: Shape, ts: np.ndarray) -> Contact:
    """Box ``a``, sphere ``b``."""
    half = cast(Box, box).half_extents
    rot, origin = tb[:3, :3], tb[:3, 3]
    c = ts[:3, 3]
    local = rot.T @ (c - origin)
    clamped = np.clip(local, -half, half)
    r = cast(Sphere, sphere).radius
    gap = local - clamped
    dist = float(np.linalg.norm(gap))
    if dist > 0.0:
        n = rot @ (gap / dist)
        pa = origin + rot @ clamped
        return Contact(dist - r, n, pa, c - r * n)
    depth = half - np.abs(local)  # the centre is inside: leave by the nearest face
    k = int(np.argmin(depth))
    sign = 1.0 if local[k] >= 0.0 else -1.0
    face = local.copy()
    face[k] = sign * half[k]
    n = rot[:, k] * sign
    return Contact(-float(depth[k]) - r, n, origin + rot @ face, c - r * n)


def support_below(shape: Shape, pose: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The point (3,) of ``shape`` at ``pose`` lowest along ``normal`` (unit, world)."""
    rot, c = pose[:3, :3], pose[:3, 3]
    kind = shape.kind
    if kind in _ROUND:
        z = rot[:, 2]
        h = cast(Round, shape).half_length
        s = float(normal @ z)
        end = c - h * z if s > 0.0 else c + h * z
        if s == 0.0:
            end = c.copy()
        return end - cast(Round, shape).radius * normal
    if kind == BOX:
        local = rot.T @ normal
        half = cast(Box, shape).half_extents
        return c + rot @ (-np.sign(local) * half)
    if kind == CYLINDER:
        z = rot[:, 2]
        s = float(normal @ z)
        h = cast(Cylinder, shape).half_length
        end = c - math.copysign(h, s) * z if s != 0.0 else c.copy()
        radial = normal - s * z
        norm = float(np.linalg.norm(radial))
        if norm > 1e-15:
            end = end - cast(Cylinder, shape).radius * radial / norm
        return end
    raise ValueError(f"no support point for shape kind {kind}")


def _plane_any(tp: np.ndarray, shape: Shape, ts: np.ndarray) -> Contact:
    """Plane ``a`` (the half-space ``z ≤ 0`` of ``tp``), any shape ``b``."""
    n = tp[:3, 2].copy()
    pb = support_below(shape, ts, n)
    d = float(n @ (pb - tp[:3, 3]))
    return Contact(d, n, pb - d * n, pb)


def distance(sa: Shape, ta: np.ndarray, sb: Shape, tb: np.ndarray) -> Contact:
    """The :class:`Contact` of shape ``sa`` at world pose ``ta`` (4, 4) and ``sb`` at ``tb``."""
    ka, kb = sa.kind, sb.kind
    if ka == PLANE and kb == PLANE:
        raise ValueError("the distance of two planes is not defined")
    if kb == PLANE:
        return _plane_any(tb, sa, ta).swapped()
    if ka == PLANE:
        return _plane_any(ta, sb, tb)
    if ka in _ROUND and kb in _ROUND:
        return _round_round(sa, ta, sb, tb)
    if ka == BOX and kb == SPHERE:
        return _box_sphere(sa, ta, sb, tb)
    if kb == BOX and ka == SPHERE:
        return _box_sphere(sb, tb, sa, ta).swapped()
    return coal_distance(sa, ta, sb, tb)


def bounding_radius(shape: Shape) -> float:
    """The radius [m] of the smallest sphere about the shape's origin that holds it."""
    kind = shape.kind
    if kind in _ROUND:
        return cast(Round, shape).radius + cast(Round, shape).half_length
    if kind == CYLINDER:
        return math.hypot(cast(Cylinder, shape).radius, cast(Cylinder, shape).half_length)
    if kind == BOX:
        return float(np.linalg.norm(cast(Box, shape).half_extents))
    raise ValueError(f"no bounding sphere for shape kind {kind}")


def bounding_spheres(sa: Shape, ta: np.ndarray, sb: Shape, tb: np.ndarray) -> Contact:
    """The contact of the two shapes' bounding spheres (:func:`bounding_radius`): a distance
    never above the shapes' own (they hold the shapes), the answer of a deep penetration whose
    depth coal's EPA does not resolve (it returns a non-finite one)."""
    ca, cb = ta[:3, 3], tb[:3, 3]
    ra, rb = bounding_radius(sa), bounding_radius(sb)
    delta = cb - ca
    dist = float(np.linalg.norm(delta))
    n = delta / dist if dist > _EPS else _any_normal(ta[:3, 2])
    return Contact(dist - ra - rb, n, ca + ra * n, cb - rb * n)


# ------------------------------------------------------------------------------ coal
def _coal() -> Any:
    try:
        import coal
    except ImportError as exc:  # pragma: no cover - coal ships with pin
        raise MissingDependencyError(
            "this shape pair (a box with a capsule or box, or a cylinder) needs coal; install "
            "it with `pip install 'qpik[collision]'`"
        ) from exc
    return coal


def coal_geometry(shape: Shape) -> Any:
    """The coal collision geometry of ``shape`` (same frame conventions)."""
    coal = _coal()
    kind = shape.kind
    if kind == SPHERE:
        return coal.Sphere(cast(Sphere, shape).radius)
    if kind == CAPSULE:
        cap = cast(Capsule, shape)
        return coal.Capsule(cap.radius, cap.length)
    if kind == CYLINDER:
        cyl = cast(Cylinder, shape)
        return coal.Cylinder(cyl.radius, cyl.length)
    if kind == BOX:
        return coal.Box(*cast(Box, shape).size)
    return coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)


def coal_distance(sa: Shape, ta: np.ndarray, sb: Shape, tb: np.ndarray) -> Contact:
    """:func:`distance` computed by coal (signed; GJK/EPA tolerance 1e-12)."""
    coal = _coal()
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-12
    req.epa_tolerance = 1e-12
    res = coal.DistanceResult()
    t1 = coal.Transform3s(ta[:3, :3].copy(), ta[:3, 3].copy())
    t2 = coal.Transform3s(tb[:3, :3].copy(), tb[:3, 3].copy())
    d = float(coal.distance(coal_geometry(sa), t1, coal_geometry(sb), t2, req, res))
    pa, pb = np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())
    if not (math.isfinite(d) and np.all(np.isfinite(pa)) and np.all(np.isfinite(pb))):
        return bounding_spheres(sa, ta, sb, tb)  # coal's penetration solver gave up
    n = np.array(res.normal, dtype=float)
    norm = float(np.linalg.norm(n))
    n = n / norm if norm > 0.0 else _any_normal(pb - pa)
    return Contact(d, n, pa, pb)
