"""The error of the bounding capsules of the Panda's collision meshes.

    python -m experiments.mesh_capsules

For every ``<mesh>`` collision of example-robot-data's Panda URDF: the capsule of
:func:`qpik.collision.mesh.bounding_capsule` (it holds every vertex), and its excess over the
mesh's convex hull, :func:`qpik.collision.mesh.capsule_excess` (the largest distance from a
point of the capsule's surface to the hull, on a 2,000-point lattice): a distance computed on
the capsule is at most that much below the mesh's (never above it).
"""

from __future__ import annotations

import os

from qpik.collision.mesh import bounding_capsule, capsule_excess, load_vertices
from qpik.collision.urdf_links import load_model
from qpik.robots import from_urdf

from .collision_scenes import panda_urdf


def main() -> int:
    """Print one row per mesh (module doc)."""
    robot = from_urdf(panda_urdf(), "panda_hand", a_max=10.0)
    model = load_model(robot)
    base = os.path.dirname(robot.source)
    print("| link | capsule radius [mm] | length [mm] | excess over the hull [mm] |")
    print("| --- | --- | --- | --- |")
    for link in model.links:
        for col in link.collisions:
            if col.geometry.mesh is None:
                continue
            verts = load_vertices(col.geometry.mesh.filename, col.geometry.mesh.scale, base, "")
            cap, pose = bounding_capsule(verts)
            excess = capsule_excess(verts, cap, pose)
            print(f"| {link.name} | {cap.radius * 1e3:.1f} | {cap.length * 1e3:.1f} | "
                  f"{excess * 1e3:.1f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
