"""The online cold start's worst control cycle while it plans over cycles, and the time to
report an unreachable start.

    python -m experiments.plan_realtime [--out DIR] [--quick]

:class:`qpik.motion.ColdStart` built without ``q`` plans its move over its first cycles, a
bounded piece of work per cycle (``planning_budget`` work units, ``planning_time`` of wall time;
:mod:`qpik.motion.planning`), while the arm holds rest. Each move is driven from a hand-written
ideal loop (``q ← q + v dt``, ``dt`` = 1 ms, the model's ``x(q)`` measured, ``use_jerk`` on)
from rest at a random home to a reachable target ``x(q_home + δ)``, ``|δ_i| ≤ 0.6`` rad (the
homes of ``tests/test_online_cold_start.py``'s random moves), up to the handover. Every
``step()`` call is timed with ``time.perf_counter`` (wall) and ``time.thread_time`` (the
thread's CPU time: the wall time less the preemptions of a shared machine). Per move: the worst
cycle (all cycles, the planning cycles alone), the planning cycles and the planning wall time;
reported: the median over the moves of each move's worst cycle, and the worst over the moves,
also for the moving (QP) cycles alone: on a shared machine the wall worst of every kind of
cycle is a preemption (the CPU time shows the work).
One move per arm runs first, untimed (numba compiles its kernels on the first use).
The same moves run again with an actuator model (``actuator_lag``: seeded per-joint lags of
2–8 ms, :mod:`qpik.motion.actuator`), reported beside.

Unreachable starts: targets at 1.5–2x the arm's reach from its base, in seeded random
directions: the cycles until the status first reads ``line_infeasible`` (that many ms of a 1 kHz
loop) and the wall time of those ``step()`` calls.
"""

from __future__ import annotations

import gc
import time
from pathlib import Path
from typing import Any

import numpy as np

from qpik import ControllerConfig, QPController
from qpik.motion import ColdStart, MotionPhase, MotionStatus
from qpik.robots import BUILTIN
from qpik.sim.scenario import chain_reach

from .common import exit_main, write_json

NAME = "plan_realtime"
SEED = 19
LAG_SEED = 20  # the actuator model's lags
DT = 1e-3  # [s]
ARMS = ("paper_arm", "panda")
MOVES, QUICK_MOVES = 20, 3
UNREACHABLE, QUICK_UNREACHABLE = 10, 2
SPREAD = 0.6  # [rad]
MAX_CYCLES = 20_000


def random_moves(robot: Any, rng: np.random.Generator, count: int):  # type: ignore[no-untyped-def]
    """Homes inside the limits (0.3 rad margin) and targets ``x(q_home + δ)``."""
    lim = robot.limits
    lo, hi = np.maximum(lim.q_min + 0.3, -np.pi), np.minimum(lim.q_max - 0.3, np.pi)
    for _ in range(count):
        q0 = rng.uniform(lo, hi)
        q1 = np.clip(q0 + rng.uniform(-SPREAD, SPREAD, q0.size), lo, hi)
        yield q0, robot.position(q1)


def arm_controller(arm: str) -> tuple[Any, QPController]:
    """The built-in ``arm`` and its controller (``dt`` = 1 ms, ``use_jerk`` on)."""
    robot = BUILTIN[arm]()
    return robot, QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01, use_jerk=True))


def drive(motion: ColdStart, q0: np.ndarray, *, until_infeasible: bool = False) -> dict[str, Any]:
    """Drive ``motion`` from rest at ``q0`` to the handover; per-cycle wall and CPU times."""
    q, v, a = q0.copy(), np.zeros(q0.size), np.zeros(q0.size)
    wall, cpu, planning = [], [], []
    reported = None
    gc.disable()
    try:
        for k in range(MAX_CYCLES):
            t0, c0 = time.perf_counter(), time.thread_time()
            out = motion.step(q, v, a_prev=a)
            c1, t1 = time.thread_time(), time.perf_counter()
            wall.append(t1 - t0)
            cpu.append(c1 - c0)
            planning.append(out.kind.value == "hold")
            if reported is None and out.status is MotionStatus.LINE_INFEASIBLE:
                reported = k + 1
                if until_infeasible:
                    break
            if out.phase is not MotionPhase.COLD_START:
                break
            a, v = (out.v - v) / DT, out.v
            q = q + v * DT
    finally:
        gc.enable()
    w, c, p = np.array(wall), np.array(cpu), np.array(planning)
    info = motion.info()
    return {
        "cycles": int(w.size),
        "worst_wall_ms": float(w.max() * 1e3),
        "worst_cpu_ms": float(c.max() * 1e3),
        "worst_planning_wall_ms": float(w[p].max() * 1e3) if p.any() else 0.0,
        "worst_planning_cpu_ms": float(c[p].max() * 1e3) if p.any() else 0.0,
        "worst_moving_wall_ms": float(w[~p].max() * 1e3) if (~p).any() else 0.0,
        "worst_moving_cpu_ms": float(c[~p].max() * 1e3) if (~p).any() else 0.0,
        "planning_cycles": int(p.sum()),
        "plan_time_ms": float(info.get("plan_time", np.nan) * 1e3),
        "status": motion.status.value,
        "reported_cycles": reported,
        "reported_wall_ms": None if reported is None else float(w[:reported].sum() * 1e3),
    }


def summary(rows: list[dict[str, Any]], key: str) -> dict[str, float]:
    vals = np.array([r[key] for r in rows], dtype=float)
    return {"median": float(np.median(vals)), "max": float(vals.max())}


def run(out: Path, quick: bool = False, **_: Any) -> dict[str, Any]:
    """Worst ``ColdStart.step()`` while planning over cycles; the unreachable start's report."""
    rng = np.random.default_rng(SEED)
    result: dict[str, Any] = {"arms": {}, "summary": []}
    for arm in ARMS:
        robot, ctrl = arm_controller(arm)
        moves = list(random_moves(robot, rng, (QUICK_MOVES if quick else MOVES) + 1))
        q_w, x_w = moves[0]
        drive(ColdStart(ctrl, x_w), q_w)  # warm-up: numba compiles on first use
        rows = [drive(ColdStart(ctrl, x), q0) for q0, x in moves[1:]]
        # the same moves with an actuator model (qpik.motion.actuator): lags of 2-8 ms
        lag = np.random.default_rng(LAG_SEED).uniform(0.002, 0.008, robot.n)
        drive(ColdStart(ctrl, x_w, actuator_lag=lag), q_w)  # warm-up
        lagged = [drive(ColdStart(ctrl, x, actuator_lag=lag), q0) for q0, x in moves[1:]]
        base, reach = robot.base[:3, 3], chain_reach(robot)
        far = []
        for q0, _ in moves[1 : 1 + (QUICK_UNREACHABLE if quick else UNREACHABLE)]:
            d = rng.normal(size=3)
            x = base + rng.uniform(1.5, 2.0) * reach * d / np.linalg.norm(d)
            far.append(drive(ColdStart(ctrl, x), q0, until_infeasible=True))
        entry = {
            "moves": rows,
            "unreachable": far,
            "worst_wall_ms": summary(rows, "worst_wall_ms"),
            "worst_cpu_ms": summary(rows, "worst_cpu_ms"),
            "worst_planning_wall_ms": summary(rows, "worst_planning_wall_ms"),
            "worst_planning_cpu_ms": summary(rows, "worst_planning_cpu_ms"),
            "worst_moving_wall_ms": summary(rows, "worst_moving_wall_ms"),
            "worst_moving_cpu_ms": summary(rows, "worst_moving_cpu_ms"),
            "planning_cycles": summary(rows, "planning_cycles"),
            "plan_time_ms": summary(rows, "plan_time_ms"),
            "converged": sum(r["status"] == "converged" for r in rows),
            "unreachable_reported": sum(r["reported_cycles"] is not None for r in far),
            "unreachable_cycles": summary(
                [r for r in far if r["reported_cycles"] is not None], "reported_cycles"
            )
            if any(r["reported_cycles"] is not None for r in far)
            else None,
        }
        entry["actuator_model"] = {
            "lags_s": lag.tolist(),
            "moves": lagged,
            "worst_wall_ms": summary(lagged, "worst_wall_ms"),
            "worst_cpu_ms": summary(lagged, "worst_cpu_ms"),
            "worst_moving_cpu_ms": summary(lagged, "worst_moving_cpu_ms"),
            "converged": sum(r["status"] == "converged" for r in lagged),
        }
        result["arms"][arm] = entry
        s = entry
        result["summary"].append(
            f"{arm}: worst step() median/max over {len(rows)} moves: wall "
            f"{s['worst_wall_ms']['median']:.3f}/{s['worst_wall_ms']['max']:.3f} ms, CPU "
            f"{s['worst_cpu_ms']['median']:.3f}/{s['worst_cpu_ms']['max']:.3f} ms (planning cycles "
            f"wall {s['worst_planning_wall_ms']['median']:.3f}, CPU "
            f"{s['worst_planning_cpu_ms']['median']:.3f} ms; moving cycles wall "
            f"{s['worst_moving_wall_ms']['median']:.3f}, CPU "
            f"{s['worst_moving_cpu_ms']['median']:.3f} ms); planning "
            f"cycles {s['planning_cycles']['median']:.0f} (plan wall "
            f"{s['plan_time_ms']['median']:.1f} ms); converged {s['converged']}/{len(rows)}"
        )
        lm = entry["actuator_model"]
        result["summary"].append(
            f"{arm} with the actuator model: worst step() median/max over {len(lagged)} moves: "
            f"wall {lm['worst_wall_ms']['median']:.3f}/{lm['worst_wall_ms']['max']:.3f} ms, CPU "
            f"{lm['worst_cpu_ms']['median']:.3f}/{lm['worst_cpu_ms']['max']:.3f} ms (moving "
            f"cycles CPU {lm['worst_moving_cpu_ms']['median']:.3f} ms); converged "
            f"{lm['converged']}/{len(lagged)}"
        )
        uc = entry["unreachable_cycles"]
        result["summary"].append(
            f"{arm}: unreachable start reported {entry['unreachable_reported']}/{len(far)}, "
            + ("" if uc is None else f"after median/max {uc['median']:.0f}/{uc['max']:.0f} cycles")
        )
    write_json(out / f"{NAME}.json", result)
    return result


if __name__ == "__main__":
    exit_main(run, NAME)
