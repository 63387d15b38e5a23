"""The collision case of ``qpik bench`` (:mod:`experiments.bench_step`): Panda pose + posture +
20 active capsule pairs, qpik beside mink with its collision limit.

The Panda of example-robot-data's URDF (arm ``panda_urdf``), its collision meshes as bounding
capsules (:func:`qpik.collision.urdf_geometry`, the finger boxes left out), three capsule
obstacles (radius 4 cm, length 0.3 m) about 0.5 m in front of, beside and above the base, and
20 link–obstacle pairs, all within ``d_influence`` = 5 m, so every step has 20 collision rows
(``d_min`` 1 cm). On the pose-task states of the bench (the DH Panda's closed loop, its pose
targets):

* ``qp pose + posture + 20 capsule pairs``: ``QPController.step`` with strict levels
  ``PoseTask`` (gain :data:`~experiments.bench_step.GAIN`) above ``PostureTask`` (toward the
  first state) and :class:`qpik.limits.CollisionLimit` (its compiled rows);
* ``mink FrameTask + PostureTask + CollisionAvoidanceLimit (20 pairs)``: mink's pose + posture
  step of :func:`experiments.bench_step.mink_pose_posture` on the MJCF of the same arm and
  capsules (:func:`experiments.collision_mjcf.scene_mjcf`) with ``CollisionAvoidanceLimit`` on
  the same pairs (detection distance 5 m).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from qpik.errors import MissingDependencyError

PAIRS = 20
D_INFLUENCE = 5.0  # [m]: every pair is active


def _scene(urdf: Any) -> Any:
    from qpik.collision import Capsule, Obstacle, RobotGeometry, urdf_geometry
    from qpik.collision.shapes import segment_pose
    from qpik.limits import CollisionLimit

    full = urdf_geometry(urdf)
    geom = RobotGeometry(urdf, [c for c in full.colliders if c.shape.kind != 3], full.links)
    obstacles = []
    for name, a, b in (
        ("front", (0.5, -0.3, 0.3), (0.5, 0.3, 0.3)),
        ("side", (0.0, 0.6, 0.2), (0.3, 0.6, 0.6)),
        ("above", (-0.2, -0.2, 1.3), (0.2, 0.2, 1.3)),
    ):
        pose, length = segment_pose(a, b)
        obstacles.append(Obstacle(Capsule(0.04, length), pose, name=name))
    limit = CollisionLimit(geom, obstacles, d_influence=D_INFLUENCE, self_collision=False)
    limit.obstacle_pairs = limit.obstacle_pairs[:PAIRS]
    return limit


def collision_cases(
    panda: Any, states: Any, rotations: list[np.ndarray], notes: list[str]
) -> list[Any]:
    """The two cases (module doc); empty, with a note, without the URDF, mink or coal."""
    from . import bench_step as bs

    try:
        urdf = bs.panda_from_urdf(panda)
        limit = _scene(urdf)
    except MissingDependencyError as exc:
        notes.append(f"collision case skipped: {exc}")
        return []
    from qpik.controller import QPController
    from qpik.tasks import PoseTask, PostureTask

    arm = "panda_urdf"
    targets = []
    for R, x in zip(rotations, states.X, strict=True):
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = R, x
        targets.append(t)
    ctrl = QPController(urdf, bs._config("daqp"))
    posture = PostureTask(states.Q[0], gain=bs.POSTURE_GAIN)
    Q, V, _U = states.rows()
    info: dict[str, Any] = {"pairs": PAIRS, "rows_per_step": []}
    pc = time.perf_counter

    def qpik_run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
        for i in range(start, stop):
            tasks = [[PoseTask(targets[i], gain=bs.GAIN)], [posture]]
            t0 = pc()
            ctrl.step(Q[i], V[i], tasks=tasks, limits=[limit])
            out[pos] = pc() - t0
            pos += 1

    info["rows_per_step"] = int(limit.compute(urdf, Q[0], bs.DT).G.shape[0])
    cases = [bs.Case(f"qp pose + posture + {PAIRS} capsule pairs", arm, qpik_run, info)]
    try:
        cases.append(_mink_case(urdf, limit, states, rotations))
    except MissingDependencyError as exc:
        notes.append(f"mink collision case skipped: {exc}")
    return cases


def _mink_case(urdf: Any, limit: Any, states: Any, rotations: list[np.ndarray]) -> Any:
    from . import bench_step as bs

    try:
        import mink
        import mujoco
    except ImportError as exc:
        raise MissingDependencyError(f"mink and mujoco are needed: {exc}") from exc
    from .collision_mjcf import scene_mjcf

    xml, names, obs_names = scene_mjcf(urdf, limit.geometry, list(limit.obstacles))
    model = mujoco.MjModel.from_xml_string(xml)
    configuration = mink.Configuration(model)
    frame = mink.FrameTask("ee", "site", position_cost=1.0, orientation_cost=1.0,
                           gain=bs.GAIN * bs.DT)  # fmt: skip
    posture = mink.PostureTask(model, cost=bs.POSTURE_COST, gain=bs.POSTURE_GAIN * bs.DT)
    posture.set_target(states.Q[0])
    pairs = [([names[i]], [obs_names[k]]) for i, k in limit.obstacle_pairs]
    velocities = {f"joint{j + 1}": float(v) for j, v in enumerate(urdf.limits.v_max)}
    limits = [
        mink.ConfigurationLimit(model, gain=bs.LIMIT_GAIN),
        mink.VelocityLimit(model, velocities),
        mink.CollisionAvoidanceLimit(
            model,
            pairs,
            minimum_distance_from_collisions=limit.d_min,
            collision_detection_distance=D_INFLUENCE,
        ),
    ]
    tasks = [frame, posture]

    def step(q: np.ndarray, target: Any) -> np.ndarray:
        configuration.update(q)
        frame.set_target(target)
        return mink.solve_ik(configuration, tasks, bs.DT, "daqp", damping=1e-12, limits=limits)

    def target(R: np.ndarray, x: np.ndarray) -> Any:
        return mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), x)

    peer = bs.PeerPoseStep(target, step, mink.exceptions.NoSolutionFound)
    info: dict[str, Any] = {"pairs": len(pairs)}
    block = bs.peer_pose_block(peer, states, rotations, info)
    name = f"mink FrameTask + PostureTask + CollisionAvoidanceLimit ({len(pairs)} pairs)"
    return bs.Case(name, "panda_urdf", block, info)
