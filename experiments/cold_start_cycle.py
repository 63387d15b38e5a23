"""The online cold start's moving cycle against the plain tasks step on the same arm.

    python -m experiments.cold_start_cycle [--out DIR] [--quick]

For the paper arm and the Panda, seeded moves of :mod:`experiments.plan_realtime` (a random home,
a reachable target ``x(q_home + δ)``), each driven from rest by a hand-written ideal loop
(``q ← q + v dt``, ``dt`` = 1 ms, ``use_jerk`` on) up to the handover. Every ``ColdStart.step``
of the moving phase (after the planning cycles) is timed with ``time.perf_counter``, and then,
in a loop of its own over the same states (so that neither is timed right after the other has
loaded its code and data), one plain tasks step
``QPController.step(q, v, tasks=[[PositionTask], [PostureTask]], a_prev=a)`` of a second
controller of the same configuration (a position task toward the move's target, its target
moved by ``set_target`` each cycle, a posture task toward the home): the step a user would
write without the cold start. Reported per arm: the medians of both over all moving cycles
(pooled over the moves) and their ratio, the target of which is ≤ 2.
"""

from __future__ import annotations

import gc
import time
from pathlib import Path
from typing import Any

import numpy as np

from qpik import ControllerConfig, QPController
from qpik.motion import ColdStart, MotionPhase
from qpik.tasks import PositionTask, PostureTask

from .common import exit_main
from .plan_realtime import ARMS, DT, MAX_CYCLES, SEED, arm_controller, random_moves

NAME = "cold_start_cycle"
MOVES, QUICK_MOVES = 10, 2


def drive(
    motion: ColdStart, plain: QPController, q0: np.ndarray, x: np.ndarray
) -> tuple[list[float], list[float]]:
    """Moving-cycle times of ``motion`` and of the plain tasks step on the same states [s]:
    the cold start's loop first, alone, its moving states recorded; then the plain step alone
    on those states, so that neither runs with the other's code and data just loaded."""
    q, v, a = q0.copy(), np.zeros(q0.size), np.zeros(q0.size)
    position, posture = PositionTask(x, gain=5.0), PostureTask(q0.copy(), gain=1.0)
    levels = [[position], [posture]]
    cold, tasks, states = [], [], []
    pc = time.perf_counter
    gc.disable()
    try:
        for _ in range(MAX_CYCLES):
            t0 = pc()
            out = motion.step(q, v, a_prev=a)
            t1 = pc()
            if out.phase is not MotionPhase.COLD_START:
                break
            if out.kind.value != "hold":  # moving
                cold.append(t1 - t0)
                states.append((q, v, a))
            a, v = (out.v - v) / DT, out.v
            q = q + v * DT
        for q, v, a in states:
            t2 = pc()
            position.set_target(x)
            plain.step(q, v, tasks=levels, a_prev=a)
            tasks.append(pc() - t2)
    finally:
        gc.enable()
    return cold, tasks


def run(out: Path, quick: bool = False, **_: Any) -> dict[str, Any]:
    """``ColdStart.step`` in its moving cycles against the plain tasks step (module doc)."""
    moves = QUICK_MOVES if quick else MOVES
    rng = np.random.default_rng(SEED)
    result: dict[str, Any] = {"arms": {}, "moves": moves, "summary": []}
    for arm in ARMS:
        robot, ctrl = arm_controller(arm)
        plain = QPController(robot, ControllerConfig(dt=DT, scale_weight=0.01, use_jerk=True))
        drawn = list(random_moves(robot, rng, moves + 1))
        q_w, x_w = drawn[0]
        drive(ColdStart(ctrl, x_w), plain, q_w, x_w)  # warm-up: numba compiles on first use
        cold, tasks = [], []
        for q0, x in drawn[1:]:
            c, t = drive(ColdStart(ctrl, x), plain, q0, x)
            cold += c
            tasks += t
        cm, tm = float(np.median(cold) * 1e6), float(np.median(tasks) * 1e6)
        result["arms"][arm] = {
            "cycles": len(cold),
            "cold_start_median_us": cm,
            "tasks_step_median_us": tm,
            "ratio": cm / tm,
            "plain_engine": plain.tasks_engine,
        }
        result["summary"].append(
            f"{arm}: ColdStart.step {cm:.1f} µs, tasks step {tm:.1f} µs, ratio {cm / tm:.2f} "
            f"(target ≤ 2), {len(cold)} moving cycles"
        )
    return result


if __name__ == "__main__":
    exit_main(run, NAME)
