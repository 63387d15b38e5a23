"""The pairs of a collision limit (:mod:`qpik.limits.collision`): the robot's own pairs worth a
row (:func:`self_pairs`, the rule of MoveIt's collision-matrix generator), every movable shape
with every obstacle (:func:`obstacle_pairs`), or pairs given by name (:func:`named_pairs`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .distance import distance
from .geometry import RobotGeometry
from .obstacles import Obstacle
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


def obstacle_pairs(geometry: RobotGeometry, count: int) -> list[tuple[int, int]]:
    """Every ``(collider, obstacle)`` index pair for ``count`` obstacles, but the shapes on the
    base (body 0): they cannot move, so a row on them could not be met."""
    return [(i, k) for i, c in enumerate(geometry.colliders) if c.body > 0 for k in range(count)]


def named_pairs(
    geometry: RobotGeometry, obstacles: Sequence[Obstacle], pairs: Sequence[tuple[str, str]]
) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """The self pairs ``(i, j)`` and the obstacle pairs ``(i, k)`` (collider and obstacle
    indices) of ``pairs``, each a robot link name with a link or an obstacle name (every shape
    of each). A pair that is not two names, a name that is no link with a shape and no
    obstacle, or two obstacles raise :class:`GeometryError`, naming the pair."""
    by_link: dict[str, list[int]] = {}
    for i, c in enumerate(geometry.colliders):
        by_link.setdefault(c.link, []).append(i)
    obs = {o.name: k for k, o in enumerate(obstacles)}
    valid = sorted(set(by_link) | set(obs))
    self_p: list[tuple[int, int]] = []
    obs_p: list[tuple[int, int]] = []
    for m, pair in enumerate(pairs):
        if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
            raise GeometryError(f"pairs[{m}] must be (name, name), got {pair!r}")
        a, b = map(str, pair)
        for name in (a, b):
            if name not in by_link and name not in obs:
                raise GeometryError(
                    f"pairs[{m}] names {name!r}, which is no link with a shape and no "
                    f"obstacle; valid names: {valid}"
                )
        if a in obs and b in obs:
            raise GeometryError(f"pairs[{m}] = {pair!r} names two obstacles")
        if a in obs:
            a, b = b, a
        if b in obs:
            obs_p += [(i, obs[b]) for i in by_link[a]]
        else:
            self_p += [(i, j) for i in by_link[a] for j in by_link[b] if i != j]
    return self_p, obs_p
