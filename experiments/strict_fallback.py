"""Fallback rate of strict two-level closed loops, per solver.

Two loops, ``q ← q + v dt`` with ``dt = 1 ms``, every installed solver, no injected fault (a
FALLBACK step is a stage the solver could not solve):

1. **u form** (``config.priority = "strict"``) on the paper arm: ``u = 20 (x* − x)``, the
   null-space term ``z = 50 ∇w`` as the second stage, a new random target (often unreachable)
   every 300 steps;
2. **tasks form** on the Panda: ``[[PoseTask(T*, 5 /s)], [PostureTask(q_home, 2 /s)]]``, a new
   random reachable target pose every 500 steps.

Run: ``python -m experiments.strict_fallback [--steps N] [--solvers ...]
[--strict-regularization EPS]``; prints one markdown table.
"""

from __future__ import annotations

import argparse

import numpy as np

import qpik
from qpik import ControllerConfig, QPController, StepStatus
from qpik.tasks import PoseTask, PostureTask


def _u_form(solver: str, steps: int, rng: np.random.Generator, eps: float) -> tuple[int, int]:
    robot = qpik.robots.paper_arm()
    cfg = ControllerConfig(
        solver=solver, priority="strict", nullspace_gain=50.0, strict_regularization=eps
    )
    ctrl = QPController(robot, cfg)
    q, v = np.array([0.2, 0.5, 0.4, -0.3, 0.6]), np.zeros(robot.n)
    fallbacks = limited = 0
    for k in range(steps):
        if k % 300 == 0:
            target = rng.normal(size=3) * 0.1  # [m], reach 0.135 m
        res = ctrl.step(q, v, 20.0 * (target - robot.position(q)))
        fallbacks += res.status is StepStatus.FALLBACK
        limited += bool(res.active.any())
        v = res.v
        q = q + v * cfg.dt
    return fallbacks, limited


def _tasks_form(solver: str, steps: int, rng: np.random.Generator, eps: float) -> tuple[int, int]:
    robot = qpik.robots.panda()
    ctrl = QPController(robot, ControllerConfig(solver=solver, strict_regularization=eps))
    home = 0.5 * (robot.limits.q_min + robot.limits.q_max)
    q, v = home.copy(), np.zeros(robot.n)
    fallbacks = limited = 0
    for k in range(steps):
        if k % 500 == 0:
            q_goal = np.clip(
                home + rng.normal(size=robot.n) * 0.4, robot.limits.q_min, robot.limits.q_max
            )
            pose = PoseTask(robot.pose(q_goal), gain=5.0)
        levels = [[pose], [PostureTask(home, gain=2.0)]]
        res = ctrl.step(q, v, tasks=levels)
        fallbacks += res.status is StepStatus.FALLBACK
        limited += bool(res.active.any())
        v = res.v
        q = q + v * ctrl.config.dt
    return fallbacks, limited


def main(argv: list[str] | None = None) -> None:
    """Print the fallback rate of each loop and solver (module doc)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="steps per loop and solver")
    parser.add_argument("--solvers", nargs="*", default=None, help="default: all installed")
    parser.add_argument(
        "--strict-regularization", type=float, default=1e-5, help="ε [m] of the first level"
    )
    args = parser.parse_args(argv)
    eps = args.strict_regularization
    print("| solver | u form: fallback | bound active | tasks form: fallback | bound active |")
    print("|---|---|---|---|---|")
    for solver in args.solvers or qpik.available_solvers():
        fu, lu = _u_form(solver, args.steps, np.random.default_rng(1), eps)
        ft, lt = _tasks_form(solver, args.steps, np.random.default_rng(2), eps)
        n = args.steps
        print(
            f"| {solver} | {fu}/{n} ({100 * fu / n:.2f} %) | {100 * lu / n:.0f} % "
            f"| {ft}/{n} ({100 * ft / n:.2f} %) | {100 * lt / n:.0f} % |"
        )


if __name__ == "__main__":
    main()
