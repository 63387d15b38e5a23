"""The robot's own pairs worth a collision row: :func:`self_pairs` (the rule of MoveIt's
collision-matrix generator, :mod:`qpik.limits.collision`)."""

from __future__ import annotations

import numpy as np

from .distance import distance
from .geometry import RobotGeometry
from .shapes import GeometryError

ALWAYS = 0.95  # a pair in contact in at least this fraction of random samples is left out


def self_pairs(
    geometry: RobotGeometry, rng: np.random.Generator, samples: int = 200
) -> list[tuple[int, int]]:
    """Collider index pairs ``(i, j)``, ``i < j``, worth checking (module doc): not on one
    body or adjacent bodies, not in contact at ``q = 0`` (clipped into the position limits) or
    in ``≥ 95 %`` of ``samples`` uniform random configurations drawn with ``rng``."""
    if not isinstance(rng, np.random.Generator):
        raise GeometryError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    cols = geometry.colliders
    cand = [
        (i, j)
        for i in range(len(cols))
        for j in range(i + 1, len(cols))
        if abs(cols[i].body - cols[j].body) > 1
    ]
    if not cand:
        return []
    lim = geometry.robot.limits
    lo = np.where(np.isfinite(lim.q_min), lim.q_min, -np.pi)
    hi = np.where(np.isfinite(lim.q_max), lim.q_max, np.pi)
    qs = [np.clip(np.zeros(lim.n), lo, hi)] + [rng.uniform(lo, hi) for _ in range(samples)]
    hits = np.zeros((len(qs), len(cand)), dtype=bool)
    for k, q in enumerate(qs):
        poses = geometry.place(q).poses
        for m, (i, j) in enumerate(cand):
            hits[k, m] = distance(cols[i].shape, poses[i], cols[j].shape, poses[j]).d < 0.0
    keep = ~hits[0] & (hits[1:].mean(axis=0) < ALWAYS)
    return [p for p, ok in zip(cand, keep, strict=True) if ok]
