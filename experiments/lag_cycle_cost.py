"""The cost of a mid-move cycle of the online cold start with the actuator model off and on.

    python -m experiments.lag_cycle_cost --out DIR [--quick]

For each arm (the paper arm, the Panda; ``dt`` = 1 ms, ``use_jerk`` on, as
``experiments/plan_realtime.py``) seeded random moves (its homes and targets) are driven from
rest to the handover on an ideal loop (``q ← q + v dt``), planned at construction, three ways in
the same process, interleaved move by move: the actuator model off, on (``actuator_lag`` a
per-joint lag of 2–8 ms, :mod:`qpik.motion.actuator`), and a plain
:meth:`QPController.step <qpik.QPController.step>` with the same feedback ``u`` at each visited
state (the cost of a tracking cycle), and the tasks form with one
:class:`~qpik.tasks.PositionTask` toward the cycle's reference (``step(q, v, tasks=[task])``).
Timed with ``time.perf_counter`` around each call, only
the cycles in the middle of the move (``0.2 ≤ τ/T ≤ 0.8``, command kind ``QP``), garbage
collection off. Reported: the median and the 99th percentile over all those cycles, and the
ratio of the medians to the tasks step's.
"""

from __future__ import annotations

import gc
import time
from pathlib import Path
from typing import Any

import numpy as np

from qpik import QPController
from qpik.motion import ColdStart, MotionPhase
from qpik.tasks import PositionTask

from .common import exit_main, write_json
from .plan_realtime import DT, MAX_CYCLES, arm_controller, random_moves

NAME = "lag_cycle_cost"
SEED = 23
ARMS = ("paper_arm", "panda")
MOVES, QUICK_MOVES = 12, 3
GAIN = 50.0


def drive(
    ctrl: QPController, x: np.ndarray, q0: np.ndarray, lag: np.ndarray | None
) -> dict[str, list[float]]:
    """One move from rest at ``q0``; the mid-move cycle times [s] of ``step()`` and of a plain
    controller step at the same states."""
    motion = ColdStart(ctrl, x, q=q0, actuator_lag=lag)
    q, v, a = q0.copy(), np.zeros(q0.size), np.zeros(q0.size)
    cold, plain, tasks = [], [], []
    task = PositionTask(x, gain=GAIN)
    gc.disable()
    try:
        for _ in range(MAX_CYCLES):
            t0 = time.perf_counter()
            out = motion.step(q, v, a_prev=a)
            t1 = time.perf_counter()
            if out.phase is not MotionPhase.COLD_START:
                break
            if 0.2 <= out.progress <= 0.8 and out.kind.value == "qp":
                cold.append(t1 - t0)
                u = GAIN * (out.reference - ctrl.robot.position(q))
                t2 = time.perf_counter()
                ctrl.step(q, v, u, a_prev=a)
                t3 = time.perf_counter()
                task.set_target(out.reference)
                ctrl.step(q, v, tasks=[task], a_prev=a)
                tasks.append(time.perf_counter() - t3)
                plain.append(t3 - t2)
            a, v = (out.v - v) / DT, out.v
            q = q + v * DT
    finally:
        gc.enable()
    return {"cold": cold, "plain": plain, "tasks": tasks}


def stats(times: list[float]) -> dict[str, float]:
    t = np.array(times) * 1e3
    return {"median_ms": float(np.median(t)), "p99_ms": float(np.percentile(t, 99))}


def run(out: Path, quick: bool = False, **_: Any) -> dict[str, Any]:
    """Mid-move cycle times, model off and on, and the plain step's."""
    rng = np.random.default_rng(SEED)
    result: dict[str, Any] = {"arms": {}, "summary": []}
    for arm in ARMS:
        robot, ctrl = arm_controller(arm)
        lag = rng.uniform(0.002, 0.008, robot.n)
        moves = list(random_moves(robot, rng, (QUICK_MOVES if quick else MOVES) + 1))
        q_w, x_w = moves[0]
        for model in (None, lag):  # warm-up: numba compiles on first use
            drive(ctrl, x_w, q_w, model)
        times: dict[str, list[float]] = {"off": [], "on": [], "plain": [], "tasks": []}
        for q0, x in moves[1:]:
            off = drive(ctrl, x, q0, None)
            on = drive(ctrl, x, q0, lag)
            times["off"] += off["cold"]
            times["on"] += on["cold"]
            times["plain"] += off["plain"] + on["plain"]
            times["tasks"] += off["tasks"] + on["tasks"]
        entry = {key: stats(val) for key, val in times.items()}
        entry["cycles"] = {key: len(val) for key, val in times.items()}
        base = entry["tasks"]["median_ms"]
        entry["ratio_off"] = entry["off"]["median_ms"] / base
        entry["ratio_on"] = entry["on"]["median_ms"] / base
        result["arms"][arm] = entry
        result["summary"].append(
            f"{arm}: mid-move step() median (p99) model off {entry['off']['median_ms']:.3f} "
            f"({entry['off']['p99_ms']:.3f}) ms, on {entry['on']['median_ms']:.3f} "
            f"({entry['on']['p99_ms']:.3f}) ms; plain step {entry['plain']['median_ms']:.3f} ms, "
            f"tasks step {base:.3f} ms; ratio to the tasks step off "
            f"{entry['ratio_off']:.2f}, on {entry['ratio_on']:.2f} "
            f"({entry['cycles']['on']} cycles on)"
        )
    write_json(out / f"{NAME}.json", result)
    return result


if __name__ == "__main__":
    exit_main(run, NAME)
