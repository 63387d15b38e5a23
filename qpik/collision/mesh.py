r"""A mesh as its bounding capsule.

:func:`bounding_capsule` takes the mesh's vertices ``x_k``, its principal axis ``a`` (largest
variance) through the centroid ``c``, the radius ``r = max_k ρ_k`` (``ρ_k`` the distance of
``x_k`` from the axis) and the smallest segment ``[c + t_lo a, c + t_hi a]`` whose capsule holds
every vertex: with ``t_k = aᵀ(x_k − c)``, a vertex beyond the top end is inside when
``(t_k − t_hi)² + ρ_k² ≤ r²``, so ``t_hi = max_k (t_k − √(r² − ρ_k²))`` and likewise
``t_lo = min_k (t_k + √(r² − ρ_k²))``. The capsule is convex and holds every vertex, so it
holds the mesh's convex hull: distances to it never exceed the mesh's.

:func:`capsule_excess` states the bound's error: the largest distance from a point of the
capsule's surface to the mesh's convex hull (sampled), computed with coal.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .shapes import Capsule, GeometryError, segment_pose


def load_vertices(filename: str, scale: Any, base_dir: str, where: str) -> np.ndarray:
    """The vertices (k, 3) [m] of a URDF ``<mesh>`` (``package://`` and relative paths resolved
    by yourdfpy's handler), times its ``scale``."""
    try:
        import trimesh
        import yourdfpy

        path = yourdfpy.filename_handler_magic(filename, dir=base_dir)
        loaded = trimesh.load(path, force="mesh")
        vertices = np.asarray(loaded.vertices, dtype=float)
    except Exception as exc:
        raise GeometryError(f"{where}: could not read mesh {filename!r}: {exc}") from None
    if vertices.ndim != 2 or vertices.shape[0] < 2 or not np.all(np.isfinite(vertices)):
        raise GeometryError(f"{where}: mesh {filename!r} has no finite vertices")
    if scale is not None:
        vertices = vertices * np.broadcast_to(np.asarray(scale, dtype=float), (3,))
    return vertices


def bounding_capsule(vertices: np.ndarray) -> tuple[Capsule, np.ndarray]:
    """The capsule (module doc) and its pose (4, 4) in the vertices' frame."""
    pts = np.asarray(vertices, dtype=float)
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    a = vt[0]
    t = (pts - c) @ a
    radial = pts - c - np.outer(t, a)
    rho = np.linalg.norm(radial, axis=1)
    r = max(float(rho.max()), 1e-6)
    room = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
    t_hi, t_lo = float(np.max(t - room)), float(np.min(t + room))
    if t_hi < t_lo:  # every vertex fits in one sphere: a capsule of length 0 at the middle
        t_hi = t_lo = 0.5 * (t_hi + t_lo)
    pose, length = segment_pose(c + t_lo * a, c + t_hi * a)
    if length == 0.0:
        pose[:3, 3] = c + t_lo * a
    return Capsule(r, length), pose


def capsule_excess(
    vertices: np.ndarray, capsule: Capsule, pose: np.ndarray, samples: int = 2000
) -> float:
    """The largest distance [m] from ``samples`` points of the capsule's surface (a fixed
    lattice) to the convex hull of ``vertices``: how much the capsule overstates the mesh."""
    import coal
    import trimesh

    hull = trimesh.convex.convex_hull(np.asarray(vertices, dtype=float))
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(len(hull.faces), len(hull.vertices))
    mesh.addVertices(np.asarray(hull.vertices, dtype=float))
    mesh.addTriangles(np.asarray(hull.faces, dtype=np.int64))
    mesh.endModel()
    mesh.buildConvexHull(True, "Qt")
    convex = mesh.convex
    k = int(np.sqrt(samples))
    u, w = np.meshgrid(np.linspace(0, 2 * np.pi, k, endpoint=False), np.linspace(-1, 1, k))
    h, r = capsule.half_length, capsule.radius
    # a lattice on the cylinder part and the two caps
    z_c = w * h
    side = np.stack([r * np.cos(u), r * np.sin(u), z_c], axis=-1).reshape(-1, 3)
    polar = np.arccos(np.clip(w, -1, 1)).reshape(-1)
    cap = np.stack(
        [r * np.sin(polar) * np.cos(u.reshape(-1)), r * np.sin(polar) * np.sin(u.reshape(-1))],
        axis=-1,
    )
    top = np.column_stack([cap, h + r * np.abs(np.cos(polar))])
    bottom = np.column_stack([cap, -h - r * np.abs(np.cos(polar))])
    local = np.vstack([side, top, bottom])
    world = local @ pose[:3, :3].T + pose[:3, 3]
    req, point = coal.DistanceRequest(), coal.Sphere(1e-12)
    eye = coal.Transform3s()
    worst = 0.0
    for p in world:
        res = coal.DistanceResult()
        d = coal.distance(point, coal.Transform3s(np.eye(3), p), convex, eye, req, res)
        worst = max(worst, float(d))
    return worst
