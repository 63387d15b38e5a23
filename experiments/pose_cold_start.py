"""The online pose cold start from a plain user loop: line, orientation, sync time, bounds.

For each arm (the 7-DOF URDF example arm ``example_arm7`` and the Panda, DH) and each of
:data:`N_MOVES` seeded moves (homes uniform in the joint range shrunk by 0.3 rad; targets
``X(q_home + δ)``, ``|δ_i| ≤ 0.35`` rad, kept when 0.1–0.2 m and 20–40° away), a
:class:`qpik.motion.ColdStart` with the (4, 4) target (``use_jerk`` on, ``dt`` = 1 ms, the full
null-space gain 1) is driven by ``q ← q + v dt`` from rest, with the model's pose
as the measurement, until 50 ms after the handover, planned at each share ``η`` of the joint
limits in :data:`SPEED_FRACTIONS`. Reported per move: the planned duration
``T``, the handover time, the synchronisation time (first time after which the position error
stays below 0.1 mm and the orientation error below 1e-3 rad), the largest distance of the tip to
the straight segment before the handover, the final position and orientation errors, the samples
over the joint position, velocity, acceleration and jerk limits (finite differences from rest),
and the handover velocity jump over ``a_max dt``.

``python -m experiments.pose_cold_start --out DIR [--quick]`` (quick: 2 moves per arm).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from qpik import ControllerConfig, QPController
from qpik.motion import ColdStart, MotionPhase
from qpik.robots import example_arm7, panda
from qpik.trajectory import segment_distance

from .common import exit_main

SEED = 5
N_MOVES, N_MOVES_QUICK = 6, 2
DT = 1e-3  # [s]
AFTER = 50  # cycles run after the handover
POSITION_EPS, ANGLE_EPS = 1e-4, 1e-3  # [m], [rad]
SPEED_FRACTIONS = (0.8, 1.0)  # η: a 20 % margin, and the full limits (ColdStart's default) [1]


def angle(r: np.ndarray) -> np.ndarray:
    """Rotation angles [rad] of (..., 3, 3) matrices."""
    return np.linalg.norm(Rotation.from_matrix(r).as_rotvec(), axis=-1)


def moves(robot: Any, rng: np.random.Generator, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` (home, target pose) pairs (module doc)."""
    lim = robot.limits
    lo, hi = np.maximum(lim.q_min + 0.3, -np.pi), np.minimum(lim.q_max - 0.3, np.pi)
    out = []
    while len(out) < count:
        q0 = rng.uniform(lo, hi)
        x0, x1 = robot.pose(q0), robot.pose(np.clip(q0 + rng.uniform(-0.35, 0.35, 7), lo, hi))
        dist = np.linalg.norm(x1[:3, 3] - x0[:3, 3])
        turn = float(angle(x1[:3, :3] @ x0[:3, :3].T))
        if 0.1 <= dist <= 0.2 and np.deg2rad(20.0) <= turn <= np.deg2rad(40.0):
            out.append((q0, x1))
    return out


def over_limits(q: np.ndarray, v: np.ndarray, lim: Any) -> dict[str, int]:
    """Samples over each limit (velocity, acceleration, jerk by differences from rest)."""
    a = np.diff(np.vstack([np.zeros((1, v.shape[1])), v]), axis=0) / DT
    j = np.diff(np.vstack([np.zeros((1, v.shape[1])), a]), axis=0) / DT
    rel = 1.0 + 1e-9
    return {
        "position": int(np.sum((q < lim.q_min - 1e-9) | (q > lim.q_max + 1e-9))),
        "velocity": int(np.sum(np.abs(v) > lim.v_max * rel)),
        "acceleration": int(np.sum(np.abs(a) > lim.a_max * rel)),
        "jerk": int(np.sum(np.abs(j) > lim.j_max * rel)),
    }


def one_move(robot: Any, q0: np.ndarray, target: np.ndarray, eta: float) -> dict[str, Any]:
    """Drive one move planned at ``η = eta`` (module doc) and measure it."""
    ctrl = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01, use_jerk=True))
    motion = ColdStart(ctrl, target, nullspace_gain=1.0, speed_fraction=eta, q=q0)
    q, v, a = q0.copy(), np.zeros(robot.n), np.zeros(robot.n)
    qs, vs, h, k = [q.copy()], [], None, 0
    while h is None or k < h + AFTER:
        out = motion.step(q, v, a_prev=a)
        if h is None and out.phase is not MotionPhase.COLD_START:
            h, status = k, out.status.value
        a, v = (out.v - v) / DT, out.v
        q = q + v * DT
        qs.append(q.copy())
        vs.append(v.copy())
        k += 1
    Q, V = np.array(qs), np.array(vs)
    poses = np.array([robot.pose(qk) for qk in Q])
    x0 = poses[0]
    e_p = np.linalg.norm(poses[:, :3, 3] - target[:3, 3], axis=1)
    e_r = angle(target[:3, :3] @ poses[:, :3, :3].transpose(0, 2, 1))
    bad = np.flatnonzero((e_p >= POSITION_EPS) | (e_r >= ANGLE_EPS))
    sync = (int(bad[-1]) + 1) * DT if bad.size else 0.0
    dev = segment_distance(poses[: h + 1, :3, 3], x0[:3, 3], target[:3, 3])
    jump = np.max(np.abs(V[h] - V[h - 1]) / (robot.limits.a_max * DT))
    return {
        "status": status,
        "feasible": bool(motion.plan is not None and motion.plan.feasible),
        "planned_s": motion.duration,
        "handover_s": h * DT,
        "sync_s": sync,
        "line_deviation_m": float(dev.max()),
        "final_position_error_m": float(e_p[h]),
        "final_orientation_error_rad": float(e_r[h]),
        "over_limits": over_limits(Q, V, robot.limits),
        "handover_jump_over_amax_dt": float(jump),
    }


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Largest (and median) of each figure over the moves of one arm."""
    keys = ("line_deviation_m", "final_orientation_error_rad", "final_position_error_m")
    out: dict[str, Any] = {f"max_{k}": max(r[k] for r in rows) for k in keys}
    out["median_sync_s"] = float(np.median([r["sync_s"] for r in rows]))
    out["max_sync_minus_planned_s"] = max(r["sync_s"] - r["planned_s"] for r in rows)
    out["max_handover_jump_over_amax_dt"] = max(r["handover_jump_over_amax_dt"] for r in rows)
    out["over_limits"] = sum(sum(r["over_limits"].values()) for r in rows)
    out["statuses"] = sorted({r["status"] for r in rows})
    return out


def run(out_dir: str | Path, quick: bool = False, **_: Any) -> dict[str, Any]:
    """Every move of both arms (module doc)."""
    del out_dir
    count = N_MOVES_QUICK if quick else N_MOVES
    arms = {"example_arm7": example_arm7(), "panda": panda()}
    cases: dict[str, list[dict[str, Any]]] = {}
    for name, robot in arms.items():
        pairs = moves(robot, np.random.default_rng(SEED), count)
        for eta in SPEED_FRACTIONS:
            cases[f"{name} η={eta}"] = [one_move(robot, q0, x1, eta) for q0, x1 in pairs]
    summary = {name: summarise(rows) for name, rows in cases.items()}
    lines = [
        f"{name}: line ≤ {s['max_line_deviation_m'] * 1e3:.3g} mm, orientation ≤ "
        f"{s['max_final_orientation_error_rad']:.3g} rad, position ≤ "
        f"{s['max_final_position_error_m'] * 1e3:.3g} mm, sync median {s['median_sync_s']:.3f} s "
        f"(≤ planned + {s['max_sync_minus_planned_s'] * 1e3:.0f} ms), over limits "
        f"{s['over_limits']}, handover |Δv| ≤ {s['max_handover_jump_over_amax_dt']:.3g} a_max dt, "
        f"{s['statuses']}"
        for name, s in summary.items()
    ]
    return {"summary": lines, "per_arm": summary, "cases": cases}


if __name__ == "__main__":
    exit_main(run, "pose_cold_start")
