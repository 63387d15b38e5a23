"""Safety of the collision rows on seeded random scenes, qpik beside mink.

    python -m experiments.collision_scenes [--scenes N | --full | --only I,J,...] [--seconds S]
        [--seed K] [--no-mink] [--jobs J] [--out DIR]
    python -m experiments.collision_scenes --trace I     (qpik on scene I: :func:`trace_scene`)
    python -m experiments.collision_scenes --scenes N --speeds [I,J,...]   (:func:`speed_lines`)

Each scene (``numpy.random.default_rng([seed, i])``) takes one arm, alternately the 7-DOF
example arm (:func:`qpik.robots.example_arm7`, one 5 cm capsule per link,
:meth:`~qpik.collision.geometry.RobotGeometry.capsule_chain`) and the Panda of
example-robot-data (its URDF collision meshes as bounding capsules, the finger boxes left
out), a table (a plane 5 cm below the lowest point the first moving link reaches) and 1–4
spheres (radius 4–10 cm) or capsules (radius 3–6 cm, length 10–30 cm): the first on the line
from the tip to the target (the target is "behind" it), the second 1 mm – ``d_influence``
from a random link (the start is inside ``d_influence``), the others anywhere in reach; each
moves, with probability 1/2, at a constant 5–20 cm/s in a random direction whose path keeps
``d_influence`` clear of the base and the first link (which only turns about its own axis: no
motion of the arm gets them out of the way, so ``d_min`` would not be reachable; a direction is
redrawn up to 20 times, then the obstacle stands still). Start and target
configurations are uniform in 80 % of the joint ranges, with every pair at least ``d_min`` +
1 mm apart at the start (so ``d_min`` is reachable from the start). ``d_min`` = 1 cm,
``d_influence`` = 10 cm.

Closed loop at 1 kHz for ``--seconds`` (2 s): the command integrates, ``q ← q + v dt``; the
obstacles move between steps. qpik: :class:`~qpik.QPController` (daqp), strict levels
``PoseTask`` (gain 5 /s) above ``PostureTask`` (toward the start), with
:class:`~qpik.limits.CollisionLimit` (self pairs by :func:`~qpik.limits.collision.self_pairs`
and every link–obstacle pair). mink 1.3: ``FrameTask`` + ``PostureTask`` (gain ``5 dt``),
``ConfigurationLimit``, ``VelocityLimit`` and ``CollisionAvoidanceLimit`` on the same pairs
(:mod:`experiments.collision_mjcf`). After every step the experiment's own checker (pinocchio
+ coal, :mod:`experiments.collision_check`) measures the smallest distance of those pairs.

Printed per method: steps; steps more than 1 mm inside the margin (``d < d_min − 1 mm``) and
the scenes with one (listed below the table, with their arms); the deepest step into the
margin; scenes ending in contact (``d < 0``); joint-box violations (qpik: outside the step's
box by 1e-9) and NaN; relaxed (qpik) or infeasible (mink) steps; targets reached at the end
(≤ 5 mm, ≤ 0.05 rad). Scenes with and without moving obstacles are counted apart, and so are
the scenes *pinched* at their first step more than 1 mm inside: there no joint velocity within
``v_max`` (at any acceleration, ignoring the position limits) makes every pair within
``d_min`` + 3 mm separate (:func:`separation_speed`, a linear programme on the checker's own
distances), so from that step on no controller keeps the margin of all of them. It says
nothing about the steps before, where looking further ahead might have left the trap.

Scenes are independent tasks (:func:`scene_tallies`) run by :func:`experiments.common.parallel`
on ``--jobs`` workers, each saved as it finishes under ``DIR/checkpoints/collision_scenes``: a
rerun with the same settings and ``--out`` resumes. ``--full`` is the 10,000 scenes of the
safety claim (2·10⁷ steps per method at the default 2 s). The table and the command that made
it are printed and written to ``DIR/collision_scenes.md``.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from qpik import ControllerConfig, QPController
from qpik.collision.geometry import RobotGeometry
from qpik.collision.obstacles import Obstacle
from qpik.collision.shapes import Capsule, Plane, Sphere, translation
from qpik.collision.urdf import urdf_geometry
from qpik.limits import CollisionLimit
from qpik.robots import example_arm7, from_urdf
from qpik.step import StepStatus
from qpik.tasks import PoseTask, PostureTask
from qpik.tasks.pose import pose_error

DT = 1e-3
D_MIN, D_INFLUENCE = 0.01, 0.1
GAIN = 5.0  # [1/s] pose and posture task gain
TOL_MM = 1.0  # a step more than this [mm] inside the margin counts
PINCH_NEAR = 3e-3  # [m]: the pairs within d_min + this that separation_speed asks to separate
REACHED = (5e-3, 0.05)  # [m], [rad]


def panda_urdf() -> str:
    """The Panda URDF of example-robot-data."""
    from importlib import metadata

    files = metadata.files("example-robot-data") or []
    found = [f for f in files if str(f).endswith("panda_description/urdf/panda.urdf")]
    return str(found[0].locate())


@dataclass
class Arm:
    """A robot, its geometry and its URDF (for the checker)."""

    robot: Any
    geometry: RobotGeometry
    urdf: str
    table_z: float


def arms() -> list[Arm]:
    """The two arms of the experiment (module doc)."""
    a7 = example_arm7()
    panda = from_urdf(panda_urdf(), "panda_hand", a_max=10.0, j_max=1000.0)
    full = urdf_geometry(panda)
    caps = RobotGeometry(panda, [c for c in full.colliders if c.shape.kind != 3], full.links)
    out = []
    for robot, geom in ((a7, RobotGeometry.capsule_chain(a7, 0.05)), (panda, caps)):
        low = np.inf
        for c, pose in zip(geom.colliders, geom.place(np.zeros(robot.n)).poses, strict=True):
            if c.body == 1:
                low = min(low, pose[2, 3] - c.shape.half_length - c.shape.radius)
        out.append(Arm(robot, geom, robot.source, float(min(0.0, low - 0.05))))
    return out


def _random_q(robot: Any, rng: np.random.Generator) -> np.ndarray:
    lim = robot.limits
    mid, half = 0.5 * (lim.q_min + lim.q_max), 0.4 * (lim.q_max - lim.q_min)
    return rng.uniform(mid - half, mid + half)


def _obstacle(rng: np.random.Generator, centre: np.ndarray, name: str) -> Obstacle:
    if rng.random() < 0.5:
        shape: Any = Sphere(rng.uniform(0.04, 0.1))
        pose = translation(*centre)
    else:
        shape = Capsule(rng.uniform(0.03, 0.06), rng.uniform(0.1, 0.3))
        pose = np.eye(4)
        pose[:3, :3] = Rotation.random(random_state=rng).as_matrix()
        pose[:3, 3] = centre
    velocity = None
    if rng.random() < 0.5:
        u = rng.normal(size=3)
        velocity = rng.uniform(0.05, 0.2) * u / np.linalg.norm(u)
    return Obstacle(shape, pose, velocity, name=name)


@dataclass
class Scene:
    """One scene: arm, start, target, obstacles (their start poses), the limit."""

    arm: Arm
    q0: np.ndarray
    target: np.ndarray
    obstacles: list[Obstacle]
    starts: list[np.ndarray]
    moving: bool
    limit: CollisionLimit = field(repr=False)


def _base_envelope(arm: Arm) -> tuple[float, float]:
    """``(ρ, z)``: the largest distance from the base's vertical axis and the top [m] of the
    shapes on bodies 0 and 1 (the base, and the first link, which only turns about that axis)."""
    rho, top = 0.0, -np.inf
    poses = arm.geometry.place(np.zeros(arm.robot.n)).poses
    for c, pose in zip(arm.geometry.colliders, poses, strict=True):
        if c.body <= 1:
            h, r = c.shape.half_length, c.shape.radius
            for end in (pose[:3, 3] - h * pose[:3, 2], pose[:3, 3] + h * pose[:3, 2]):
                rho, top = max(rho, float(np.hypot(end[0], end[1])) + r), max(top, end[2] + r)
    return rho, top


def _clear_path(arm: Arm, ob: Obstacle, rng: np.random.Generator, seconds: float) -> None:
    """Redraw a moving obstacle's velocity (up to 20 times, then hold it still) until its path
    keeps ``d_influence`` clear of the base envelope (:func:`_base_envelope`): no motion of the
    arm gets those links out of its way, so d_min would not be reachable."""
    if not np.any(ob.twist):
        return
    rho, top = _base_envelope(arm)
    extent = ob.shape.radius + ob.shape.half_length
    start = ob.pose[:3, 3].copy()
    for _ in range(20):
        path = start + np.outer(np.linspace(0.0, seconds, 41), ob.twist[:3])
        radial = np.hypot(path[:, 0], path[:, 1]) - extent
        if np.all((radial >= rho + D_INFLUENCE) | (path[:, 2] - extent >= top + D_INFLUENCE)):
            return
        u = rng.normal(size=3)
        ob.move(ob.pose, rng.uniform(0.05, 0.2) * u / np.linalg.norm(u))
    ob.move(ob.pose, np.zeros(3))


def make_scene(
    arm: Arm,
    rng: np.random.Generator,
    self_pairs: list,
    seconds: float = 2.0,
    brake_samples: int | None = None,
) -> Scene:
    """A valid random scene (module doc): resampled until every pair starts ≥ d_min + 1 mm;
    ``brake_samples`` the limit's (``None``: its default)."""
    more = {} if brake_samples is None else {"brake_samples": brake_samples}
    robot = arm.robot
    table = Obstacle(Plane(), translation(0.0, 0.0, arm.table_z), name="table")
    for _ in range(1000):
        q0, qt = _random_q(robot, rng), _random_q(robot, rng)
        tip0, target = robot.pose(q0)[:3, 3], robot.pose(qt)
        if min(tip0[2], target[2, 3]) < arm.table_z + 0.1:
            continue
        k = int(rng.integers(1, 5))
        obs = [_obstacle(rng, tip0 + rng.uniform(0.3, 0.7) * (target[:3, 3] - tip0), "o0")]
        if k > 1:  # within d_influence of a random link at the start
            placed = arm.geometry.place(q0).poses
            c = int(rng.integers(len(placed)))
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            probe = Sphere(0.06)
            centre = placed[c][:3, 3] + u * (
                arm.geometry.colliders[c].shape.radius + probe.radius + rng.uniform(0.012, 0.09)
            )
            ob = _obstacle(rng, centre, "o1")
            obs.append(Obstacle(probe, translation(*centre), ob.twist[:3], name="o1"))
        for m in range(2, k):
            obs.append(_obstacle(rng, rng.uniform([-0.6, -0.6, 0.1], [0.6, 0.6, 0.9]), f"o{m}"))
        for ob in obs:
            _clear_path(arm, ob, rng, seconds)
        limit = CollisionLimit(arm.geometry, [table, *obs], d_min=D_MIN, d_influence=D_INFLUENCE,
                               pairs=None, self_collision=False, **more)  # fmt: skip
        limit.self_pairs = list(self_pairs)
        if limit.min_distance(q0) >= D_MIN + 1e-3:
            starts = [o.pose.copy() for o in limit.obstacles]
            moving = any(np.any(o.twist) for o in limit.obstacles)
            return Scene(arm, q0, target, list(limit.obstacles), starts, moving, limit)
    raise RuntimeError("no valid scene in 1000 draws")


def _place_obstacles(scene: Scene, t: float) -> None:
    for ob, start in zip(scene.obstacles, scene.starts, strict=True):
        pose = start.copy()
        pose[:3, 3] += ob.twist[:3] * t
        ob.move(pose, ob.twist.copy())


def separation_speed(
    distances: Any, q: np.ndarray, t: float, v_max: np.ndarray, near: float = PINCH_NEAR
) -> float:
    """The largest ``s`` [m/s] such that a joint velocity ``|v_j| ≤ v_max,j`` makes every
    pair within ``d_min + near`` separate at ``ḋ_i = (∂d_i/∂q) v + ∂d_i/∂t ≥ s``: a linear
    programme (scipy's HiGHS) on the central differences (step 1e-6) of ``distances(q, t)``,
    every pair's distance (p,) at ``q`` with the obstacles at time ``t`` [s]. Negative: no
    velocity, at any acceleration, keeps all those pairs from approaching (the obstacles close
    in faster than the arm can leave them all: it is *pinched*); ``inf``: no pair is near."""
    from scipy.optimize import linprog

    h = 1e-6
    idx = np.flatnonzero(distances(q, t) <= D_MIN + near)
    if idx.size == 0:
        return float("inf")
    n = q.shape[0]
    G = np.empty((idx.size, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        G[:, j] = (distances(q + e, t)[idx] - distances(q - e, t)[idx]) / (2 * h)
    rate = (distances(q, t + h)[idx] - distances(q, t - h)[idx]) / (2 * h)
    cost = np.zeros(n + 1)
    cost[-1] = -1.0  # max s  s.t.  s − G v ≤ ∂d/∂t
    a_ub = np.hstack([-G, np.ones((idx.size, 1))])
    bounds = [(-float(x), float(x)) for x in v_max] + [(None, None)]
    res = linprog(cost, A_ub=a_ub, b_ub=rate, bounds=bounds, method="highs")
    return float(res.x[-1]) if res.status == 0 else float("nan")


def _scene_distances(scene: Scene, checker: Any) -> Any:
    """``distances(q, t)`` for :func:`separation_speed`: the checker's, the obstacles placed at
    ``t`` (the caller places them back)."""

    def distances(q: np.ndarray, t: float) -> np.ndarray:
        _place_obstacles(scene, t)
        return checker.distances(q)

    return distances


@dataclass
class Tally:
    """One method's counts over the scenes."""

    steps: int = 0
    deep_steps: int = 0
    deep_scenes: int = 0
    deep_scenes_moving: int = 0
    deep_pinched: int = 0  # of those, pinched at their first such step (separation_speed < 0)
    worst_mm: float = 0.0
    contact_end: int = 0
    box: int = 0
    nan: int = 0
    relaxed: int = 0
    reached: int = 0
    scenes: int = 0
    seconds: float = 0.0


def run_scene(scene: Scene, method: str, steps: int, checker: Any, tally: Tally) -> None:
    """Closed loop of ``method`` ("qpik" or "mink") on ``scene``; counts into ``tally``."""
    robot, lim = scene.arm.robot, scene.limit
    q, v = scene.q0.copy(), np.zeros(robot.n)
    _place_obstacles(scene, 0.0)
    if method == "qpik":
        ctl = QPController(robot, ControllerConfig(dt=DT))
        tasks = [[PoseTask(scene.target, gain=GAIN)], [PostureTask(scene.q0, gain=GAIN)]]
    else:
        from .collision_mjcf import MinkLoop

        loop = MinkLoop(robot, lim, scene.target, scene.q0, GAIN, DT)
    deep, worst, d = 0, 0.0, np.inf
    t0 = time.perf_counter()
    for k in range(steps):
        if method == "qpik":
            res = ctl.step(q, v, tasks=tasks, limits=[lim])
            v = res.v
            tally.box += int(not res.box.contains(v, 1e-9))
            tally.relaxed += int(res.status is StepStatus.RELAXED)
        else:
            v, ok = loop.step(q, DT)
            tally.relaxed += int(not ok)
        if not np.all(np.isfinite(v)):
            tally.nan += 1
            v = np.zeros_like(v)
        q = q + v * DT
        _place_obstacles(scene, (k + 1) * DT)
        d = checker.min_distance(q)
        inside = (D_MIN - d) * 1e3
        worst = max(worst, inside)
        if inside > TOL_MM and deep == 0:
            v_max = np.asarray(robot.limits.v_max, dtype=float)
            s = separation_speed(_scene_distances(scene, checker), q, (k + 1) * DT, v_max)
            tally.deep_pinched += int(s < 0.0)
            _place_obstacles(scene, (k + 1) * DT)
        deep += int(inside > TOL_MM)
    tally.seconds += time.perf_counter() - t0
    err = pose_error(scene.target, robot.pose(q))
    tally.reached += int(
        np.linalg.norm(err[:3]) <= REACHED[0] and np.linalg.norm(err[3:]) <= REACHED[1]
    )
    tally.steps += steps
    tally.deep_steps += deep
    tally.deep_scenes += int(deep > 0)
    tally.deep_scenes_moving += int(deep > 0 and scene.moving)
    tally.worst_mm = max(tally.worst_mm, worst)
    tally.contact_end += int(d < 0.0)
    tally.scenes += 1


def trace_scene(i: int, seconds: float = 2.0, seed: int = 0, every: int = 50) -> list[str]:
    """qpik's closed loop on scene ``i`` (as :func:`scene_tallies` draws it), a line per step
    from the first one more than ``TOL_MM`` inside ``d_min`` on, every ``every`` steps: the
    step, its status, the smallest checked distance [mm], the largest joint speed
    ``max |v_j|`` [rad/s] and ``max |v_j| / v_max,j``, the step's relaxation [m/s], the
    :func:`separation_speed` [mm/s] (negative: pinched); and the obstacles' speeds [m/s].
    For a scene the table lists (``--trace I``)."""
    from .collision_check import Checker

    pool, pairs = _pool(seed)
    scene = make_scene(pool[i % len(pool)], np.random.default_rng([seed, i]), pairs[i % len(pool)],
                       seconds)  # fmt: skip
    checker = Checker(scene.arm.urdf, scene.limit)
    robot, lim = scene.arm.robot, scene.limit
    v_max = np.asarray(robot.limits.v_max, dtype=float)
    q, v = scene.q0.copy(), np.zeros(robot.n)
    _place_obstacles(scene, 0.0)
    ctl = QPController(robot, ControllerConfig(dt=DT))
    tasks = [[PoseTask(scene.target, gain=GAIN)], [PostureTask(scene.q0, gain=GAIN)]]
    speeds = [float(np.linalg.norm(o.twist[:3])) for o in lim.obstacles]
    lines = [f"scene {i}: {robot.name}, obstacles {[type(o.shape).__name__ for o in lim.obstacles]}"
             f" at {[round(s, 3) for s in speeds]} m/s"]  # fmt: skip
    first = None
    for k in range(round(seconds / DT)):
        res = ctl.step(q, v, tasks=tasks, limits=[lim])
        v = res.v
        q = q + v * DT
        _place_obstacles(scene, (k + 1) * DT)
        d = checker.min_distance(q)
        if first is None and (D_MIN - d) * 1e3 > TOL_MM:
            first = k
        if first is not None and (k - first) % every == 0:
            sep = separation_speed(_scene_distances(scene, checker), q, (k + 1) * DT, v_max)
            _place_obstacles(scene, (k + 1) * DT)
            lines.append(
                f"step {k}: {res.status.value}, d {d * 1e3:.2f} mm, max |v| "
                f"{np.abs(v).max():.3f} rad/s ({np.max(np.abs(v) / v_max):.2f} v_max), "
                f"relaxation {res.relaxation:.3g} m/s, separation {sep * 1e3:.1f} mm/s"
            )
    if first is None:
        lines.append(f"no step more than {TOL_MM:g} mm inside d_min")
    return lines


FULL_SCENES = 10_000  # the scenes of --full
SPEED_BINS = (0.0, 0.08, 0.1, 0.12, 0.14, 0.16, 0.18, 0.2)  # [m/s] :func:`speed_lines`


def fastest_obstacle(i: int, seconds: float = 2.0, seed: int = 0) -> float:
    """The speed [m/s] of scene ``i``'s fastest obstacle (0: every obstacle stands still), as
    :func:`scene_tallies` draws the scene."""
    pool, pairs = _pool(seed)
    scene = make_scene(pool[i % len(pool)], np.random.default_rng([seed, i]), pairs[i % len(pool)],
                       seconds)  # fmt: skip
    return max(float(np.linalg.norm(o.twist[:3])) for o in scene.obstacles)


def speed_lines(indices: list[int], listed: list[int], seconds: float, seed: int) -> list[str]:
    """How many of the scenes ``indices`` have every obstacle at or below each speed of
    :data:`SPEED_BINS`, and the fastest obstacle of each scene in ``listed`` (``--speeds``:
    to state the obstacle speed within which a table's scenes held the margin)."""
    speeds = {i: fastest_obstacle(i, seconds, seed) for i in indices}
    lines = [f"{len(indices)} scenes; with every obstacle at or below v [m/s]:"]
    lines += [f"  v = {b:.2f}: {sum(1 for x in speeds.values() if x <= b + 1e-12)}"
              for b in SPEED_BINS]  # fmt: skip
    for i in listed:
        v = speeds[i] if i in speeds else fastest_obstacle(i, seconds, seed)
        lines.append(f"scene {i}: fastest obstacle {v:.3f} m/s")
    return lines


@functools.cache
def _pool(seed: int) -> tuple[list[Arm], list[list[tuple[int, int]]]]:
    """The arms and their self pairs (drawn from ``seed``), once per process."""
    from qpik.limits.collision import self_pairs

    pool = arms()
    pairs = [self_pairs(a.geometry, np.random.default_rng([seed, 10_000 + k])) for k, a in
             enumerate(pool)]  # fmt: skip
    return pool, pairs


def scene_tallies(
    i: int, seconds: float, seed: int, methods: tuple[str, ...], brake_samples: int | None = None
) -> dict[str, Any]:
    """Scene ``i`` (``default_rng([seed, i])``, arm ``i mod 2``) with every method: a
    :class:`Tally` per method and ``"_moving"`` (whether an obstacle moves)."""
    from .collision_check import Checker

    pool, pairs = _pool(seed)
    arm_k = i % len(pool)
    scene = make_scene(pool[arm_k], np.random.default_rng([seed, i]), pairs[arm_k], seconds,
                       brake_samples)  # fmt: skip
    checker = Checker(scene.arm.urdf, scene.limit)
    out: dict[str, Any] = {"_moving": int(scene.moving)}
    for m in methods:
        out[m] = Tally()
        run_scene(scene, m, round(seconds / DT), checker, out[m])
    return out


def merge(parts: list[Tally]) -> Tally:
    """The tallies of several scenes as one (sums; the deepest step the largest)."""
    total = Tally()
    for part in parts:
        for f in fields(Tally):
            a, b = getattr(total, f.name), getattr(part, f.name)
            setattr(total, f.name, max(a, b) if f.name == "worst_mm" else a + b)
    return total


def run(
    scenes: int,
    seconds: float,
    seed: int,
    mink: bool,
    jobs: int = 1,
    checkpoint: str | Path | None = None,
    only: list[int] | None = None,
    brake_samples: int | None = None,
) -> dict[str, Any]:
    """Every scene with every method (module doc), on ``jobs`` workers, checkpointed under
    ``checkpoint`` (a directory) when given; ``only``: those scene indices instead of
    ``range(scenes)``; ``brake_samples``: the limit's (``None``: its default)."""
    from . import collision_scenes as this  # the module by name (pickled for the workers),
    from .common import parallel  # also when it runs as __main__

    methods = ("qpik", "mink") if mink else ("qpik",)
    indices = list(range(scenes)) if only is None else list(only)
    more = () if brake_samples is None else (brake_samples,)
    tasks = [(this.scene_tallies, (i, seconds, seed, methods, *more)) for i in indices]
    results = parallel(tasks, jobs, checkpoint=checkpoint)
    tallies: dict[str, Any] = {m: merge([r[m] for r in results]) for m in methods}
    tallies["_moving"] = sum(r["_moving"] for r in results)
    names = [a.robot.name for a in _pool(seed)[0]]
    tallies["_deep"] = {  # per method: the scenes with a step > TOL_MM inside d_min
        m: [(i, names[i % len(names)], bool(r["_moving"]), bool(r[m].deep_pinched))
            for i, r in zip(indices, results, strict=True) if r[m].deep_steps]
        for m in methods
    }  # fmt: skip
    return tallies


def deep_lines(tallies: dict[str, Any]) -> list[str]:
    """Per method, the scenes with a step more than ``TOL_MM`` inside ``d_min``: their count
    by arm, by obstacles (moving or static) and pinched at their first such step
    (:func:`separation_speed` < 0), and their indices (``default_rng([seed, i])``, to rerun
    one; a pinched one marked)."""
    lines = []
    for m, deep in tallies.get("_deep", {}).items():
        if not deep:
            continue
        arms: dict[str, int] = {}
        for _i, arm, *_x in deep:
            arms[arm] = arms.get(arm, 0) + 1
        moving = sum(1 for _i, _a, mv, _p in deep if mv)
        pinched = sum(1 for *_x, pin in deep if pin)
        by_arm = ", ".join(f"{a} {k}" for a, k in sorted(arms.items()))
        scenes = ", ".join(f"{i} (pinched)" if pin else str(i) for i, _a, _m, pin in deep)
        lines.append(f"{m}: {len(deep)} scenes with a step > {TOL_MM:g} mm inside d_min "
                     f"({by_arm}; {moving} with moving obstacles, {len(deep) - moving} static; "
                     f"{pinched} pinched at their first such step): {scenes}")  # fmt: skip
    return lines


def table(tallies: dict[str, Any]) -> str:
    """The safety table (module doc) as Markdown."""
    methods = [m for m in tallies if not m.startswith("_")]
    t0 = tallies[methods[0]]
    rows = [
        ("steps", lambda t: f"{t.steps}"),
        (f"steps > {TOL_MM:g} mm inside d_min", lambda t: f"{t.deep_steps}"),
        ("scenes with such a step (moving obstacles; pinched)",
         lambda t: f"{t.deep_scenes} ({t.deep_scenes_moving}; {t.deep_pinched})"),
        ("deepest step into the margin [mm]", lambda t: f"{t.worst_mm:.2f}"),
        ("scenes ending in contact (d < 0)", lambda t: f"{t.contact_end}"),
        ("box violations / NaN", lambda t: f"{t.box} / {t.nan}"),
        ("relaxed (qpik) / infeasible (mink) steps", lambda t: f"{t.relaxed}"),
        ("targets reached (5 mm, 0.05 rad)", lambda t: f"{100 * t.reached / t.scenes:.1f} %"),
        ("wall time [s]", lambda t: f"{t.seconds:.1f}"),
    ]  # fmt: skip
    head = f"{t0.scenes} scenes ({tallies['_moving']} with moving obstacles), {DT * 1e3:g} ms steps"
    lines = [head, "", "| | " + " | ".join(methods) + " |", "| --- |" + " --- |" * len(methods)]
    for label, fn in rows:
        lines.append(f"| {label} | " + " | ".join(fn(tallies[m]) for m in methods) + " |")
    deep = deep_lines(tallies)
    return "\n".join(lines + (["", *deep] if deep else []))


def main(argv: list[str] | None = None) -> int:
    """Command line (module doc)."""
    from .checkpoint import RunInterrupted
    from .common import checkpoint_dir

    parser = argparse.ArgumentParser(prog="python -m experiments.collision_scenes",
                                     description=__doc__.split("\n\n")[0])  # fmt: skip
    parser.add_argument("--scenes", type=int, default=6, help="number of scenes (default 6)")
    parser.add_argument("--full", action="store_true", help=f"{FULL_SCENES:,} scenes")
    parser.add_argument("--seconds", type=float, default=2.0, help="closed loop per scene [s]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-mink", action="store_true", help="qpik only")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (-1: every core)")
    parser.add_argument("--out", default="results/collision", metavar="DIR",
                        help="output folder (table, checkpoints)")  # fmt: skip
    parser.add_argument("--brake-samples", type=int, metavar="K",
                        help="CollisionLimit(brake_samples=K) (default: qpik's)")  # fmt: skip
    parser.add_argument("--only", metavar="I,J,...",
                        help="only these scene indices (those a table listed)")  # fmt: skip
    parser.add_argument(
        "--trace",
        type=int,
        metavar="I",
        help="trace qpik on scene I from its first step inside the margin",
    )
    parser.add_argument(
        "--speeds",
        metavar="I,J,...",
        nargs="?",
        const="",
        help="obstacle speeds: of --scenes N, and of each scene listed",
    )
    args = parser.parse_args(argv if argv is not None else sys.argv[1:])
    if args.trace is not None:
        print("\n".join(trace_scene(args.trace, args.seconds, args.seed)))
        return 0
    if args.speeds is not None:
        listed = [int(x) for x in args.speeds.split(",") if x]
        n = FULL_SCENES if args.full else args.scenes
        print("\n".join(speed_lines(list(range(n)), listed, args.seconds, args.seed)))
        return 0
    scenes = FULL_SCENES if args.full else args.scenes
    out = Path(args.out)
    t0 = time.perf_counter()
    try:
        only = None if args.only is None else [int(x) for x in args.only.split(",") if x]
        tallies = run(scenes, args.seconds, args.seed, not args.no_mink, args.jobs,
                      checkpoint_dir(out, "collision_scenes"), only,
                      args.brake_samples)  # fmt: skip
    except RunInterrupted as exc:
        print(f"collision_scenes: {exc}", file=sys.stderr)
        return 1
    words = [
        "python -m experiments.collision_scenes",
        *(argv if argv is not None else sys.argv[1:]),
    ]
    text = f"command: `{' '.join(words)}` ({time.perf_counter() - t0:.0f} s wall)\n\n"
    text += table(tallies) + "\n"
    out.mkdir(parents=True, exist_ok=True)
    (out / "collision_scenes.md").write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
