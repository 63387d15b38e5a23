"""Per-step cost of evaluating tasks on a robot: ``evaluate_levels`` and each kinematics call.

For the Panda DH chain (``qpik.robots.panda()``), the Panda URDF of example-robot-data (tip
``panda_hand``) and the 7-DOF example arm (``qpik.robots.example_arm7()``), in one process:

* ``evaluate_levels(parse_levels(tasks), robot, q)`` for the levels ``pose+posture``
  (a :class:`~qpik.tasks.PoseTask` and a :class:`~qpik.tasks.PostureTask`) and
  ``pose+posture+manip`` (plus a :class:`~qpik.tasks.ManipulabilityTask`), followed by the
  ``robot.kinematics(q)`` the controller's step makes after it (column ``step``);
* the same levels on the robot wrapped as a user robot that has only the individual methods
  (:class:`IndividualCalls`, one copy of the robot per method so no call reuses another's
  pass): the evaluation without a shared forward pass;
* each robot method alone (``pose``, ``pose_jacobian``, ``position``, ``jacobian``,
  ``kinematics``, ``manipulability_gradient`` and, where the robot has it, ``tip_kinematics``);
* the construction of a :class:`~qpik.tasks.PoseTask` (its checks of the target), which a
  caller with a new target every cycle pays every step.

Every sample is one call at a new configuration (``CONFIGS`` seeded draws in the position
limits, cycled), timed with ``time.perf_counter_ns``, the cases of a robot taking turns sample
by sample; the table gives the median and the 90th percentile over ``--reps`` samples [µs].
The first calls (numba compilation or cache load) are not timed.

    python -m experiments.task_eval_timing [--reps 20000]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from qpik.hierarchy import evaluate_levels, parse_levels
from qpik.robots import example_arm7, from_urdf, panda
from qpik.tasks import ManipulabilityTask, PoseTask, PostureTask

SEED = 20261215
CONFIGS = 256  # distinct configurations cycled through by the samples
METHODS = ("pose", "pose_jacobian", "position", "jacobian", "kinematics")
METHODS += ("manipulability_gradient", "tip_kinematics")


def panda_urdf() -> Path:
    """The Panda URDF shipped in the example-robot-data package."""
    files = metadata.files("example-robot-data") or []
    found = [f for f in files if str(f).endswith("panda_description/urdf/panda.urdf")]
    return Path(str(found[0].locate()))


class IndividualCalls:
    """``robot`` seen as a user robot with only the individual methods, each on its own copy
    of the robot, so that no call shares a forward pass with another."""

    def __init__(self, robot: Any) -> None:
        self.name, self.limits, self.n = robot.name, robot.limits, robot.n
        self.check_q = robot.check_q
        for method in METHODS[:-1]:
            setattr(self, method, getattr(robot.with_limits(robot.limits), method))


def robots() -> dict[str, Any]:
    """The three robots, by label."""
    return {
        "panda (DH)": panda(),
        "panda (URDF)": from_urdf(panda_urdf(), "panda_hand", a_max=10.0),
        "example_arm7 (URDF)": example_arm7(),
    }


def levels(robot: Any, rng: np.random.Generator) -> dict[str, list[Any]]:
    """The task lists timed, with a reachable pose target and a random posture target."""
    q_star = rng.uniform(robot.limits.q_min, robot.limits.q_max)
    target = robot.pose(rng.uniform(robot.limits.q_min, robot.limits.q_max))
    pose = PoseTask(target, gain=2.0, position_weight=1.0, orientation_weight=0.5)
    posture = PostureTask(q_star, gain=1.0, weight=1e-3)
    return {
        "pose+posture": [pose, posture],
        "pose+posture+manip": [pose, posture, ManipulabilityTask(gain=0.1)],
    }


def interleaved(
    cases: dict[str, Callable[[np.ndarray], object]], qs: np.ndarray, reps: int
) -> dict[str, tuple[float, float]]:
    """Median and 90th percentile [µs] of each case over ``reps`` samples, the cases taking
    turns sample by sample (a change of the machine's load reaches them all alike), every call
    at the next ``q`` of ``qs`` (cycled), so no call finds the previous one's pass cached."""
    fns = list(cases.values())
    for fn in fns:
        for q in qs[:8]:
            fn(q)  # compile / load the kernels, warm the caches
    clock = time.perf_counter_ns
    samples = np.empty((len(fns), reps))
    for i in range(reps):
        for k, fn in enumerate(fns):
            q = qs[(i * len(fns) + k) % qs.shape[0]]  # a new q for every call
            t0 = clock()
            fn(q)
            samples[k, i] = clock() - t0
    med = np.median(samples, axis=1) / 1e3
    p90 = np.percentile(samples, 90, axis=1) / 1e3
    return {name: (float(med[k]), float(p90[k])) for k, name in enumerate(cases)}


def _evaluate(parsed: Any, robot: Any) -> Callable[[np.ndarray], object]:
    return lambda q: evaluate_levels(parsed, robot, q)


def _step(parsed: Any, robot: Any) -> Callable[[np.ndarray], object]:
    """The evaluation, then the ``robot.kinematics(q)`` the controller's step makes."""

    def step(q: np.ndarray) -> None:
        evaluate_levels(parsed, robot, q)
        robot.kinematics(q)

    return step


def measure(reps: int) -> list[tuple[str, str, float, float]]:
    """``(robot, case, median µs, p90 µs)`` rows (module doc)."""
    rows = []
    for label, robot in robots().items():
        rng = np.random.default_rng(SEED)
        qs = rng.uniform(robot.limits.q_min, robot.limits.q_max, size=(CONFIGS, robot.n))
        individual = IndividualCalls(robot)
        cases: dict[str, Callable[[np.ndarray], object]] = {}
        for name, tasks in levels(robot, rng).items():
            parsed = parse_levels(tasks)
            for who, r in (("", robot), (" [individual calls]", individual)):
                cases[f"step {name}{who}"] = _step(parsed, r)
                cases[f"evaluate_levels {name}{who}"] = _evaluate(parsed, r)
        for method in METHODS:
            if hasattr(robot, method):
                cases[method] = getattr(robot, method)
        target = robot.pose(qs[0])
        cases["PoseTask construction"] = lambda q, t=target: PoseTask(t, 0.0, feedforward=q[:6])
        for case, (med, p90) in interleaved(cases, qs, reps).items():
            rows.append((label, case, med, p90))
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=20000, help="samples per case")
    args = parser.parse_args(argv)
    print("| robot | case | median [µs] | p90 [µs] |")
    print("|---|---|---:|---:|")
    for label, case, med, p90 in measure(args.reps):
        print(f"| {label} | {case} | {med:.2f} | {p90:.2f} |")


if __name__ == "__main__":
    main()
