"""The collision cases of ``qpik bench`` (:mod:`experiments.bench_step`): Panda pose + posture +
20 active capsule pairs, qpik beside mink with its collision limit.

    python -m experiments.bench_collision [--steps N] [--out DIR]   (these cases alone)

The Panda of example-robot-data's URDF (arm ``panda_urdf``), its collision meshes as bounding
capsules (:func:`qpik.collision.urdf_geometry`, the finger boxes left out), three capsule
obstacles (radius 4 cm, length 0.3 m) about 0.5 m in front of, beside and above the base, and
20 link–obstacle pairs, all within ``d_influence`` = 5 m, so every step has 20 collision rows
(``d_min`` 1 cm). On the pose-task states of the bench (the DH Panda's closed loop, its pose
targets):

* ``qp pose + posture + 20 capsule pairs``: the tasks form, ``pose.set_target(T)`` then
  ``QPController.step(q, v, tasks=[[pose], [posture]], limits=[limit])``, ``PoseTask`` (gain
  :data:`~experiments.bench_step.GAIN`) above ``PostureTask`` (toward the first state) and
  :class:`qpik.limits.CollisionLimit` (its kernel rows);
* ``qp pose > posture (u form) + 20 capsule pairs``: the same problem in the ``u`` form of a
  strict controller, the whole user cycle timed: ``u = K pose_error(T, robot.pose(q))``,
  ``z = K_p (q_ref − q)``, ``step(q, v, u, z, limits=[limit])`` (the compiled step with the
  limit's kernel rows), and the same without the limit (``..., no collision``);
* ``CollisionLimit rows alone`` / ``mink CollisionAvoidanceLimit alone``: the limit's own
  per-step work on the same pairs: ``limit.compute_with_velocity(robot, q, v, dt)``
  (frames, distances, rows, the braking path), and mink's
  ``compute_qp_inequalities(configuration, dt)`` after a ``configuration.update(q)``
  outside the timed part (which leaves mink's forward kinematics out of its time);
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


def _scene(urdf: Any, brake_samples: int | None = None) -> Any:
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
    more = {} if brake_samples is None else {"brake_samples": brake_samples}
    limit = CollisionLimit(geom, obstacles, d_influence=D_INFLUENCE, self_collision=False, **more)
    limit.obstacle_pairs = limit.obstacle_pairs[:PAIRS]
    return limit


def collision_cases(
    panda: Any,
    states: Any,
    rotations: list[np.ndarray],
    notes: list[str],
    brake_samples: int | None = None,
) -> list[Any]:
    """The two cases (module doc); empty, with a note, without the URDF, mink or coal;
    ``brake_samples`` the limit's (``None``: its default)."""
    from . import bench_step as bs

    try:
        urdf = bs.panda_from_urdf(panda)
        limit = _scene(urdf, brake_samples)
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
    pose = PoseTask(targets[0], gain=bs.GAIN)
    levels = [[pose], [posture]]
    Q, V, _U = states.rows()
    info: dict[str, Any] = {"pairs": PAIRS, "rows_per_step": []}
    pc = time.perf_counter

    def qpik_run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
        for i in range(start, stop):
            t0 = pc()
            pose.set_target(targets[i])
            res = ctrl.step(Q[i], V[i], tasks=levels, limits=[limit])
            out[pos] = pc() - t0
            pos += 1
            statuses[res.status.value] = statuses.get(res.status.value, 0) + 1

    statuses: dict[str, int] = info.setdefault("statuses", {})  # every step's, warm-up included
    info["rows_per_step"] = int(limit.compute(urdf, Q[0], bs.DT).G.shape[0])
    cases = [bs.Case(f"qp pose + posture + {PAIRS} capsule pairs", arm, qpik_run, info)]
    cases += _u_form_cases(urdf, limit, states, targets)
    try:
        cases += _mink_cases(urdf, limit, states, rotations)
    except MissingDependencyError as exc:
        notes.append(f"mink collision case skipped: {exc}")
    return cases


def _u_form_cases(urdf: Any, limit: Any, states: Any, targets: list[np.ndarray]) -> list[Any]:
    from qpik.config import ControllerConfig
    from qpik.controller import QPController
    from qpik.tasks.pose import pose_error

    from . import bench_step as bs

    cfg = ControllerConfig(
        solver="daqp", damping=bs.DAMPING, nullspace_gain=bs.NULLSPACE_GAIN, dt=bs.DT,
        priority="strict",
    )  # fmt: skip
    Q, V, _U = states.rows()
    q_ref = states.Q[0]
    gain, k_p, pc = bs.GAIN, bs.POSTURE_GAIN, time.perf_counter

    def block(limits: list[Any]) -> Any:
        ctrl = QPController(urdf, cfg)
        step, fk = ctrl.step, urdf.pose

        def run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
            for i in range(start, stop):
                q, v, target = Q[i], V[i], targets[i]
                t0 = pc()
                u = gain * pose_error(target, fk(q))
                step(q, v, u, k_p * (q_ref - q), limits=limits)
                out[pos] = pc() - t0
                pos += 1

        return run

    def rows_alone(start: int, stop: int, out: np.ndarray, pos: int) -> None:
        rows = limit.compute_with_velocity
        for i in range(start, stop):
            q, v = Q[i], V[i]
            t0 = pc()
            rows(urdf, q, v, bs.DT)
            out[pos] = pc() - t0
            pos += 1

    name = "qp pose > posture (u form)"
    return [
        bs.Case(f"{name} + {PAIRS} capsule pairs", "panda_urdf", block([limit])),
        bs.Case(f"{name}, no collision", "panda_urdf", block([])),
        bs.Case(f"CollisionLimit rows alone ({PAIRS} pairs)", "panda_urdf", rows_alone),
    ]


def _mink_cases(urdf: Any, limit: Any, states: Any, rotations: list[np.ndarray]) -> list[Any]:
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
    collision, pc = limits[2], time.perf_counter
    Q, _V, _U = states.rows()

    def alone(start: int, stop: int, out: np.ndarray, pos: int) -> None:
        for i in range(start, stop):
            configuration.update(Q[i])
            t0 = pc()
            collision.compute_qp_inequalities(configuration, bs.DT)
            out[pos] = pc() - t0
            pos += 1

    return [
        bs.Case(name, "panda_urdf", block, info),
        bs.Case(f"mink CollisionAvoidanceLimit alone ({len(pairs)} pairs)", "panda_urdf", alone),
    ]


def main(argv: list[str] | None = None) -> int:
    """``python -m experiments.bench_collision [--steps N] [--out DIR] [--brake-samples K]``:
    the cases above alone, interleaved as ``qpik bench`` runs them, with the Panda's tasks-form
    pose + posture step without collision and mink's without its collision limit as
    references; prints the table of medians and ratios, writes ``DIR/bench_collision.json``."""
    import argparse
    import copy
    import json
    from pathlib import Path

    from qpik.robots import BUILTIN

    from . import bench_step as bs

    parser = argparse.ArgumentParser(prog="python -m experiments.bench_collision")
    parser.add_argument("--steps", type=int, default=5000, help="timed steps per case")
    parser.add_argument("--out", default="results/bench", help="output folder")
    parser.add_argument("--brake-samples", type=int, metavar="K",
                        help="CollisionLimit(brake_samples=K) (default: qpik's)")  # fmt: skip
    args = parser.parse_args(argv)
    rng = np.random.default_rng(bs.SEED)
    panda = BUILTIN["panda"]()
    block = min(bs.BLOCK, args.steps)
    states = bs.closed_loop_states(panda, max(args.steps, 2 * block, bs.HOLD * 4), rng)
    rotations = bs.pose_targets(panda, states, copy.deepcopy(rng))[0]
    notes: list[str] = []
    cases = collision_cases(panda, states, rotations, notes, args.brake_samples)
    peers, more = bs.peer_cases(panda, states, rotations)
    cases += [c for c in peers if "PostureTask" in c.name and c.name.startswith("mink")]
    cases += [c for c in bs.tasks_form_cases(panda, states, copy.deepcopy(rng))
              if c.name == bs.STRICT]  # fmt: skip
    times = bs.interleave(cases, states.Q.shape[0], args.steps, block, rng)
    med = {k: float(np.median(t) * 1e6) for k, t in times.items() if not k.endswith(bs.FIRST)}
    p99 = {k: float(np.percentile(times[k], 99) * 1e6) for k in med}

    def find(part: str) -> float | None:
        return next((v for k, v in med.items() if part in k), None)

    mink_of = {
        "alone": find("CollisionAvoidanceLimit alone"),
        "pairs": find("CollisionAvoidanceLimit ("),
        "plain": find("mink FrameTask + PostureTask daqp"),
    }
    head = "| case | median [µs] | p99 [µs] | mink's same problem / this |"
    lines = [f"steps per case: {args.steps}", head, "| --- | ---: | ---: | ---: |"]
    for key, value in med.items():
        kind = "alone" if "alone" in key else ("pairs" if "capsule pairs" in key else "plain")
        ref = mink_of[kind]
        ratio = f"{ref / value:.1f}" if ref and "mink" not in key else ""
        lines.append(f"| {key} | {value:.1f} | {p99[key]:.1f} | {ratio} |")
    ours = [c for c in cases if c.name == f"qp pose + posture + {PAIRS} capsule pairs"]
    statuses = ours[0].info.get("statuses", {}) if ours else {}
    if statuses:  # the tasks-form collision case's steps, warm-up and first calls included
        counts = ", ".join(f"{k} {v}" for k, v in sorted(statuses.items()))
        lines.append(f"tasks form + {PAIRS} capsule pairs, step statuses: {counts}")
    table = "\n".join(lines + [f"note: {n}" for n in notes + more])
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = {"command": f"python -m experiments.bench_collision --steps {args.steps}",
              "machine": bs.machine(), "median_us": med, "p99_us": p99,
              "statuses": statuses, "table": table}  # fmt: skip
    (out / "bench_collision.json").write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
