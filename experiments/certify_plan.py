"""The episodes of the certification campaign (:mod:`experiments.certify`, its module doc):
which arm, solver and form each runs, the draws of its settings, the arms, the start states
and the moving targets."""

from __future__ import annotations

import functools
import itertools
from typing import Any

import numpy as np

from qpik.errors import ConfigError
from qpik.robots import example_arm7, from_urdf, paper_arm

ARMS = ("paper_arm", "arm7", "panda", "ur5", "ur5_limited")
FORMS = ("u", "weighted", "strict")
DTS = (1e-3, 4e-3, 1e-2)  # [s]
STARTS = ("inside", "at_limit", "near_limit", "outside", "singular")
DAMPINGS = (1e-4, 1e-3, 1e-2, 1e-1)  # [m]
FAULT_EVERY = 6  # one episode in this many has a faulty solver
#: how episodes are allotted to the solvers (module doc)
ALLOTS = ("time", "episodes")
#: [steps/s] per worker of each solver, the "steps/s per worker" column of the 1200-episode run
#: (equal episodes, ``docs/guarantees.md``): ``allot="time"`` gives each solver episodes in
#: proportion, so that each takes about the same worker time (a solver not listed: the least)
SPEED = {"daqp": 1917, "osqp": 1319, "piqp": 1039, "quadprog": 922, "clarabel": 312,
         "proxqp": 107}  # fmt: skip


def plan(
    episodes: int, steps: int, seed: int, solvers: tuple[str, ...], allot: str = "time"
) -> list[dict[str, Any]]:
    """The episodes' specifications (module doc): which solver runs each episode by ``allot``
    (:data:`ALLOTS`), each solver's episodes cycling its arms × forms, the rest drawn."""
    if allot not in ALLOTS:
        raise ConfigError(f"allot={allot!r} is not one of {list(ALLOTS)}")
    if allot == "episodes":
        return _plan_equal(episodes, steps, seed, solvers)
    combos = list(itertools.product(ARMS, FORMS))
    weight = {s: SPEED.get(s, min(SPEED.values())) for s in solvers}
    cycle = {  # each solver's own seeded order of arms × forms
        s: np.random.default_rng(np.random.SeedSequence([seed, len(combos), j])).permutation(
            len(combos)
        )
        for j, s in enumerate(solvers)
    }
    done = dict.fromkeys(solvers, 0)
    out = []
    for i in range(episodes):
        # the solver furthest behind its share: (episodes so far + 1) / weight is smallest
        solver = min(solvers, key=lambda s: (done[s] + 1) / weight[s])
        j, done[solver] = done[solver], done[solver] + 1
        arm_name, form = combos[cycle[solver][j % len(combos)]]
        rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
        spec = _draw(rng, i, arm_name, solver, form, steps)
        spec["fault"] = bool(rng.random() < 1.0 / FAULT_EVERY)
        out.append(spec)
    return out


def _plan_equal(episodes: int, steps: int, seed: int, solvers: tuple[str, ...]) -> list[dict]:
    """``allot="episodes"``: arms × solvers × forms cycled in one seeded order, every
    :data:`FAULT_EVERY`-th episode faulty."""
    combos = list(itertools.product(ARMS, solvers, FORMS))
    order = np.random.default_rng(np.random.SeedSequence([seed, len(combos)])).permutation
    combos = [combos[j] for j in order(len(combos))]  # any len(combos) in a row: every one
    out = []
    for i in range(episodes):
        rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
        arm_name, solver, form = combos[i % len(combos)]
        spec = _draw(rng, i, arm_name, solver, form, steps)
        spec["fault"] = i % FAULT_EVERY == FAULT_EVERY - 1
        out.append(spec)
    return out


def _draw(
    rng: np.random.Generator, i: int, arm_name: str, solver: str, form: str, steps: int
) -> dict[str, Any]:
    """The drawn part of episode ``i``'s specification (``fault`` is set by the caller)."""
    spec = {
        "index": i,
        "arm": arm_name,
        "solver": solver,
        "form": form,
        "dt": float(rng.choice(DTS)),
        "jerk": bool(rng.integers(2)),
        "start": str(rng.choice(STARTS)),
        "damping": float(rng.choice(DAMPINGS)),
        "fault": False,
        "steps": steps,
    }
    spec["seed"] = int(rng.integers(2**63))
    return spec


#: ``a_max`` [rad/s²] and ``j_max`` [rad/s³] of the URDF arms (the Panda's are published)
URDF_LIMITS = {
    "panda": ([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0], [7500, 3750, 5000, 6250, 7500, 1e4, 1e4]),
    "ur5": (10.0, 5000.0),
}
URDF_FILES = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur5_limited": ("ur_description/urdf/ur5_joint_limited_robot.urdf", "tool0"),
}


@functools.cache
def arm(name: str) -> Any:
    """The robot ``name`` (``certify_plan.ARMS``), built once per process."""
    if name == "paper_arm":
        return paper_arm()
    if name == "arm7":
        return example_arm7()
    from importlib import metadata

    rel, tip = URDF_FILES[name]
    files = metadata.files("example-robot-data") or []
    path = next(str(f.locate()) for f in files if str(f).endswith(rel))
    a_max, j_max = URDF_LIMITS["panda" if name == "panda" else "ur5"]
    return from_urdf(path, tip, a_max=a_max, j_max=j_max)


@functools.cache
def reach(name: str) -> float:
    """Largest ``‖x(q)‖`` [m] over 256 seeded poses of arm ``name``: the targets' length scale."""
    robot = arm(name)
    lo, hi = joint_range(robot)
    qs = np.random.default_rng(0).uniform(lo, hi, (256, robot.n))
    return float(max(np.linalg.norm(robot.position(q)) for q in qs))


def joint_range(robot: Any) -> tuple[np.ndarray, np.ndarray]:
    """The range ``(lo, hi)`` [rad] the starts and targets are drawn from: the limits, clipped
    to ±2π."""
    lim = robot.limits
    return np.maximum(lim.q_min, -2 * np.pi), np.minimum(lim.q_max, 2 * np.pi)


def start_state(robot: Any, kind: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``(q, v_prev)`` of a start ``kind`` (module doc)."""
    lim, n = robot.limits, robot.n
    lo, hi = joint_range(robot)
    q = rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))
    v = np.zeros(n)
    pick = rng.random(n) < 0.5
    pick[rng.integers(n)] = True
    upper = rng.random(n) < 0.5
    edge = np.where(upper, hi, lo)
    sign = np.where(upper, 1.0, -1.0)
    if kind == "at_limit":
        q = np.where(pick, edge, q)
    elif kind == "near_limit":
        q = np.where(pick, edge - sign * rng.uniform(0, 1e-3, n), q)
        v = np.where(pick, sign * rng.uniform(0, 1, n) * lim.v_max, 0.0)
    elif kind == "outside":
        q = np.where(pick, edge + sign * rng.uniform(0, 0.2, n), q)
        v = rng.uniform(-1.2, 1.2, n) * lim.v_max
    elif kind == "singular":
        q = np.clip(np.zeros(n), lo, hi)
    return q, v


class Target:
    """Segments of moving targets (module doc), drawn up front for the whole episode.

    ``xd``, ``xd_dot`` (steps, 3) [m, m/s] and ``rot`` (steps, 3, 3) are the target of each
    step; with ``fault_rate``, ``armed`` (steps,) says on which steps the solver is made to
    fail. The draws come in the order of a loop that, at each step, first starts a new
    segment when the last one ended, then draws that step's fault: a segment's draws, then
    one ``random()`` per step of it (drawn at once: the same numbers).
    """

    def __init__(
        self,
        robot: Any,
        name: str,
        steps: int,
        dt: float,
        rng: np.random.Generator,
        fault_rate: float | None = None,
    ) -> None:
        self.xd, self.xd_dot = np.empty((steps, 3)), np.empty((steps, 3))
        self.rot = np.empty((steps, 3, 3))
        self.armed = np.zeros(steps, bool)
        scale, lo, hi, k = reach(name), *joint_range(robot), 0
        while k < steps:
            end = k + int(rng.integers(max(steps // 8, 1), max(steps // 2, 2)))
            pose = robot.pose(rng.uniform(lo, hi))
            if rng.random() < 0.2:  # beyond reach
                d = rng.normal(size=3)
                center = 1.3 * scale * d / np.linalg.norm(d)
            else:
                center = pose[:3, 3]
            amp = rng.uniform(0, 0.1, 3) * scale
            omega = rng.uniform(0, np.pi)
            phase = rng.uniform(0, 2 * np.pi, 3)
            stop = min(end, steps)
            if fault_rate is not None:
                self.armed[k:stop] = rng.random(stop - k) < fault_rate
            arg = omega * np.arange(k, stop)[:, None] * dt + phase
            self.xd[k:stop] = center + amp * np.sin(arg)
            self.xd_dot[k:stop] = amp * omega * np.cos(arg)
            self.rot[k:stop] = pose[:3, :3]
            k = stop
