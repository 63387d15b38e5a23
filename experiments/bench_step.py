"""Per-step latency of qpik's controllers against mink and pink, on one machine, in one process.

    python -m experiments.bench_step --out DIR [--quick] [--steps N]    (or: qpik bench)

What is timed (``time.perf_counter`` around each call, after a warm-up; GC off while timing):

* **per-step cases**, on the paper arm (5-DOF) and the Panda (7-DOF), every one on the same
  sequence of states: position task ``u = K (x_target − x(q))`` (``K`` = :data:`GAIN`), the
  null-space gradient ``z = k ∇w`` (``k`` = :data:`NULLSPACE_GAIN`), the full joint box
  (position with braking, velocity, acceleration), ``dt`` = :data:`DT`, ``λ`` = :data:`DAMPING`:

  - ``dls``: :class:`~qpik.controller.DLSController` — forward kinematics + ``J`` + analytic
    ``∇w`` + the closed-form solve; the reference of every ratio (same run, same states);
  - ``qp <solver> fast``: :class:`~qpik.controller.QPController` with the solver's fast path
    (the compiled hot path of :mod:`qpik.hotpath`), for daqp, proxqp, osqp;
  - ``qp daqp fast, numpy path``: the same with the hot path switched off (the general path);
  - ``qp <solver> qpsolvers``: ``fast_path=False`` (``qpsolvers.solve_problem`` every step),
    every installed solver;
  - ``mink``: ``Configuration.update(q)``, ``FrameTask.set_target``, ``mink.solve_ik`` with
    daqp on the MJCF of the same DH chain (:func:`qpik.robots.mjcf.load_model`, site ``ee``),
    position cost only, task gain ``K dt`` (the same ``u``), ``ConfigurationLimit`` and
    ``VelocityLimit`` (the robot's ``v_max``); mink has no acceleration limit;
  - ``pink``: the same with pink on a Pinocchio model of the same chain (Pinocchio's MJCF
    loader on that MJCF, frame ``ee``, ``velocityLimit = v_max``), ``ConfigurationLimit`` and
    ``VelocityLimit``, daqp.
  - ``mink FrameTask + PostureTask``, ``pink FrameTask + PostureTask`` (Panda): the pose
    targets of the pose-task case (:func:`pose_targets`) with position and orientation cost 1,
    and a ``PostureTask`` toward the start configuration, gain ``K_p dt`` (the posture velocity
    ``z = K_p (q_ref − q)``, ``K_p`` = :data:`POSTURE_GAIN`) and cost :data:`POSTURE_COST`, the
    weighted counterpart of qpik's strict pose > posture (:func:`mink_pose_posture`); both
    with ``ConfigurationLimit`` (gain :data:`LIMIT_GAIN`) and ``VelocityLimit``, daqp, whole
    step timed (update, errors, Jacobians, QP).

  The state sequence is a closed loop of the daqp controller toward random targets (a jump
  every :data:`HOLD` steps, ``0.2`` of the reach), so that bounds are active on a share of the
  steps (reported). Cases are **interleaved**: each round takes the next block of states and
  runs every case on it, in a shuffled order; the statistics pool the rounds. In each round a
  case first steps once on the state before its block, timed apart (``first call``): the cases
  before it have evicted its code and data from the caches, and this cold step costs several
  times the median. Pooled with the timed steps it would be one step in :data:`BLOCK`, exactly
  the 1 % that sets p99 (the JSON keeps that pooled p99 too). The p99 columns therefore
  measure the steady loop (the controller stepping every period), the ``first call`` column a
  step whose caches other code evicted. ``python -m experiments.latency_tail`` measures the
  tail's sources: pinning the process to one CPU (``os.sched_setaffinity``) does not change
  it, the per-step allocations (``np.empty`` and the result object, ~0.6 µs) have
  p99 / median 1.5–1.8, and a compiled workload of fixed length (3 and 5 µs) and no
  allocation has 1.2–1.6 (the machine's floor).
* **procedures**: the static cold start (the paper's iterations, whole procedure, from the
  scenario's ``q_home`` to the trajectory start), and the motion cold start (planning +
  executed bounded transition on a noise-free kinematic plant) as compute time per simulated
  second;
* **batched closed form**: :func:`qpik.batch.batch_dls_step` for ``N`` = :data:`BATCH_N` arms,
  per arm, for each backend (numba on every core and on one, numpy); on the Panda also the
  6-row pose closed form :func:`qpik.batch.batch_pose_dls_step`.

Ratios divide medians of the same run, same arm: they compare code, and are the figures to
compare across runs and machines; absolute times depend on the machine (reported in the JSON).
The timer's own floor (an empty timed call) is reported.
"""

from __future__ import annotations

import argparse
import copy
import gc
import json
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qpik.compiled.chain_arrays import CompiledKinematics
from qpik.config import ControllerConfig
from qpik.controller import DLSController, QPController
from qpik.errors import InvalidInputError, MissingDependencyError
from qpik.robots import BUILTIN, DHChain
from qpik.solvers import available_solvers
from qpik.testing import general_path

NAME = "bench_step"
SEED = 8
ARMS = ("paper_arm", "panda")
DT = 1e-3  # control period [s]
GAIN = 5.0  # K of u = K (x_target − x) [1/s]
DAMPING = 0.01  # λ [m]
NULLSPACE_GAIN = 50.0  # k of z = k ∇w [rad/s per m³/rad]
HOLD = 500  # steps between target jumps
JUMP = 0.2  # target jump, share of the summed link lengths [1]
BATCH_N = 10_000  # arms of the batched closed form
FULL_STEPS = 10_000  # timed steps per case (>= 10,000 for the report)
QUICK_STEPS = 200
BLOCK = 100  # consecutive states per case and round (QUICK: 50)
FAST_SOLVERS = ("daqp", "proxqp", "osqp")


# ============================================================================ states
def reach(robot: DHChain) -> float:
    """Summed link lengths ``Σ(|a| + |d|)`` plus the tool offset [m]."""
    return float(sum(abs(r.a) + abs(r.d) for r in robot.rows) + np.linalg.norm(robot.tool[:3, 3]))


def home(robot: DHChain) -> np.ndarray:
    """A start configuration [rad]: 0.4 rad on every joint, kept 0.1 rad inside the limits."""
    lim = robot.limits
    return np.clip(np.full(robot.n, 0.4), lim.q_min + 0.1, lim.q_max - 0.1)


@dataclass
class States:
    """The benchmark's input sequence: ``Q, V`` (S, n) [rad, rad/s], ``U`` (S, 3) [m/s],
    targets ``X`` (S, 3) [m], and the share of steps with a bound active."""

    Q: np.ndarray
    V: np.ndarray
    U: np.ndarray
    X: np.ndarray
    active_share: float

    def rows(self) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
        """``Q, V, U`` as lists of contiguous row vectors (what a control loop hands over)."""
        return list(self.Q), list(self.V), list(self.U)


def closed_loop_states(robot: DHChain, count: int, rng: np.random.Generator) -> States:
    """``count`` consecutive states of the daqp controller toward random targets (module doc)."""
    ctrl = QPController(robot, _config("daqp"))
    kin = CompiledKinematics(robot)
    q, v = home(robot), np.zeros(robot.n)
    x0 = kin.update(q)[0].copy()
    Q, V = np.empty((count, robot.n)), np.empty((count, robot.n))
    U, X = np.empty((count, 3)), np.empty((count, 3))
    target, active = x0, 0
    for k in range(count):
        if k % HOLD == 0:
            target = x0 + rng.normal(size=3) / np.sqrt(3.0) * JUMP * reach(robot)
        u = GAIN * (target - kin.update(q)[0])
        Q[k], V[k], U[k], X[k] = q, v, u, target
        res = ctrl.step(q, v, u)
        active += bool(res.active.any())
        v = res.v
        q = q + v * DT
    return States(Q, V, U, X, active / count)


def _config(solver: str, fast: bool = True) -> ControllerConfig:
    return ControllerConfig(
        solver=solver, fast_path=fast, damping=DAMPING, nullspace_gain=NULLSPACE_GAIN, dt=DT
    )


# ============================================================================ cases
Block = Callable[[int, int, np.ndarray, int], None]
"""``run(start, stop, out, pos)``: time steps ``start..stop-1`` into ``out[pos:]`` [s]."""


@dataclass
class Case:
    """One per-step case: its label, the arm, how its steps are timed, and facts about it."""

    name: str
    arm: str
    run: Block
    info: dict[str, Any] = field(default_factory=dict)


def controller_block(ctrl: Any, states: States) -> Block:
    """Time ``ctrl.step(q, v_prev, u)`` over the states."""
    Q, V, U = states.rows()
    step = ctrl.step
    pc = time.perf_counter

    def run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
        for i in range(start, stop):
            q, v, u = Q[i], V[i], U[i]
            t0 = pc()
            step(q, v, u)
            out[pos] = pc() - t0
            pos += 1

    return run


def with_hot_path(enabled: bool, make: Callable[[], Any]) -> Any:
    """``make()`` with the compiled steps as configured (``enabled``) or off
    (:func:`qpik.testing.general_path`)."""
    with general_path(not enabled):
        return make()


def qpik_cases(robot: DHChain, states: States) -> list[Case]:
    """``dls``, the fast paths, the numpy path and every solver through plain qpsolvers."""
    arm = robot.name
    dls = DLSController(robot, _config("daqp"))
    cases = [Case("dls", arm, controller_block(dls, states), {"hot": dls.engine != "numpy"})]
    installed = available_solvers()
    for solver in FAST_SOLVERS:
        if solver in installed:
            ctrl = QPController(robot, _config(solver))
            backend = ctrl.engine if ctrl.engine != "numpy" else "general"
            cases.append(
                Case(f"qp {solver} fast", arm, controller_block(ctrl, states), {"path": backend})
            )
    general = with_hot_path(False, lambda: QPController(robot, _config("daqp")))
    cases.append(
        Case("qp daqp fast, numpy path", arm, controller_block(general, states), {"path": "numpy"})
    )
    for solver in installed:
        ctrl = QPController(robot, _config(solver, fast=False))
        cases.append(Case(f"qp {solver} qpsolvers", arm, controller_block(ctrl, states)))
    return cases


FEED_FORWARD = np.array([0.05, 0.0, 0.02])  # u_s of the task-scaling case [m/s]
USER_ROWS = 4  # rows G v <= h of the user-rows case
ROW_MARGIN = 0.25  # the rows' margin at the box centre, share of the box's half-width [1]
POSE_TURN = 0.02  # orientation offset of the pose targets, per axis [rad]
ROW_ACTIVE_TOL = 1e-9  # a row is active when h − G v <= this [rad/s, the rows' unit]


def general_block(
    step: Callable[..., Any],
    states: States,
    kwargs: dict[str, Any],
    per_state: list[dict[str, Any]] | None = None,
) -> Block:
    """Time ``step(q, v_prev, u, **kwargs)`` over the states; ``per_state[i]`` (computed
    beforehand, outside the timed step) adds state ``i``'s own arguments."""
    Q, V, U = states.rows()
    calls = [kwargs] * len(Q) if per_state is None else [kwargs | kw for kw in per_state]
    pc = time.perf_counter

    def run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
        for i in range(start, stop):
            q, v, u, kw = Q[i], V[i], U[i], calls[i]
            t0 = pc()
            step(q, v, u, **kw)
            out[pos] = pc() - t0
            pos += 1

    return run


def feasible_rows(
    robot: DHChain, states: States, G: np.ndarray, margin: float
) -> list[dict[str, Any]]:
    """Per state, ``h = G c + |G| r`` with ``c`` the centre of the state's joint box and ``r``
    its half-width times ``margin``: ``v = c`` satisfies every row (with slack ``|G| r > 0``),
    so the rows and the box always share a point, and with ``margin < 1`` the rows cut the
    box, so they bind on a share of the states (:func:`audit_steps` counts it)."""
    ctrl = QPController(robot, _config("daqp"))
    rows = []
    for q, v in zip(states.Q, states.V, strict=True):
        box = ctrl.box(q, v)
        c, r = 0.5 * (box.lo + box.hi), margin * 0.5 * (box.hi - box.lo)
        rows.append({"G": G, "h": G @ c + np.abs(G) @ r})
    return rows


def audit_steps(
    ctrl: QPController,
    states: States,
    kwargs: dict[str, Any],
    per_state: list[dict[str, Any]] | None = None,
    z: list[np.ndarray] | None = None,
) -> dict[str, Any]:
    """What a timed case's steps do, on a controller of the same configuration over the same
    states, untimed: how many the compiled step answered (``compiled``) and how many it left
    to the general path (``general_path``: the hot path returned ``None``), the statuses
    (``fallback``, ``bound_limited``), and of the compiled ones how many ran task scaling's
    scaled QP (``scaled_qp``) and how the strict ``z`` stage ended (``z_stage_solved`` by
    daqp, ``z_stage_centre``: the centre check, ``z_stage_pinned``: no free direction);
    with rows ``G, h`` the steps with a row active (``row_active``: ``h − G v`` <=
    :data:`ROW_ACTIVE_TOL`)."""
    from qpik.hotpath import HotStepResult
    from qpik.step import StepStatus

    counts = dict.fromkeys(
        ("steps", "compiled", "general_path", "fallback", "bound_limited", "scaled_qp"), 0
    )
    stages: dict[str, int] = {}
    rows_active = 0
    Q, V, U = states.rows()
    hot = ctrl._hot
    for i, (q, v, u) in enumerate(zip(Q, V, U, strict=True)):
        kw = kwargs if per_state is None else kwargs | per_state[i]
        res = ctrl.step(q, v, u, None if z is None else z[i], **kw)
        counts["steps"] += 1
        counts["fallback"] += res.status is StepStatus.FALLBACK
        counts["bound_limited"] += res.status is StepStatus.BOUND_LIMITED
        if "G" in kw:
            rows_active += bool(np.any(kw["h"] - kw["G"] @ res.v <= ROW_ACTIVE_TOL))
        if not isinstance(res, HotStepResult):
            counts["general_path"] += 1
            continue
        counts["compiled"] += 1
        done = hot.general_stages() if hot is not None else None
        if done is not None:
            counts["scaled_qp"] += done.scaled_qp
            if done.z_stage is not None:
                stages[done.z_stage] = stages.get(done.z_stage, 0) + 1
    out: dict[str, Any] = dict(counts)
    out.update({f"z_stage_{k}": c for k, c in sorted(stages.items())})
    if any("G" in kw for kw in ([kwargs] if per_state is None else per_state)):
        out["row_active"] = rows_active
    return out


def general_form_cases(robot: DHChain, states: States, rng: np.random.Generator) -> list[Case]:
    """Task scaling (the cold start's step) and 4 user rows, each on the general path (hot
    path off) and compiled, both through ``QPController.step`` (the entry a control loop and
    the cold start call, as for ``qp daqp fast``); on the Panda the 6-row pose task (compiled,
    :func:`pose_targets`), the strict pose > posture step (:func:`strict_pose_cases`) and
    mink's ``FrameTask`` on the same targets. The rows are ``G`` (seeded, 4 × n) with the
    per-state ``h`` of :func:`feasible_rows` (margin :data:`ROW_MARGIN`). Each compiled
    case's ``info`` holds :func:`audit_steps` of its steps (``audit``)."""
    ctrl = QPController(robot, _config("daqp"))
    hot = ctrl._hot
    if hot is None:
        return []
    arm, n = robot.name, robot.n
    cases = []
    entry = {"path": hot.backend, "entry": "QPController.step"}
    if robot.name == "paper_arm":
        scaled = {"u_scalable": FEED_FORWARD, "damping": DAMPING, "nullspace_gain": 10.0}
        G = rng.normal(size=(USER_ROWS, n))
        rows = feasible_rows(robot, states, G, ROW_MARGIN)
        general = with_hot_path(False, lambda: QPController(robot, _config("daqp")))
        for label, kw, per_state in (
            ("task scaling", scaled, None),
            (f"{USER_ROWS} user rows", {}, rows),
        ):
            slow = general_block(general.step, states, kw, per_state)
            cases.append(Case(f"qp daqp {label}, general path", arm, slow, {"path": "numpy"}))
            fast = general_block(ctrl.step, states, kw, per_state)
            audit = audit_steps(QPController(robot, _config("daqp")), states, kw, per_state)
            cases.append(Case(f"qp daqp {label}, compiled", arm, fast, {**entry, "audit": audit}))
    else:
        rotations, U6 = pose_targets(robot, states, rng)
        pose = States(states.Q, states.V, U6, states.X, 0.0)
        block = general_block(ctrl.step, pose, {})
        audit = audit_steps(QPController(robot, _config("daqp")), pose, {})
        cases.append(
            Case("qp daqp pose task (6 rows), compiled", arm, block, {**entry, "audit": audit})
        )
        strict = strict_pose_cases(robot, pose)
        for case in strict:
            if case.name.endswith(", compiled"):
                case.info["audit"] = audit_strict_pose(robot, pose)
        cases += strict
        try:
            info: dict[str, Any] = {}
            peer = mink_pose_block(robot, states, rotations, info)
            cases.append(Case("mink FrameTask pose daqp", arm, peer, info))
        except MissingDependencyError:
            pass
    return cases


def audit_strict_pose(robot: DHChain, pose: States) -> dict[str, Any]:
    """:func:`audit_steps` of the strict pose > posture step of :func:`strict_pose_cases`
    (the same controller configuration and posture velocity ``z = K_p (q_ref − q)``,
    ``K_p`` = :data:`POSTURE_GAIN`)."""
    cfg = ControllerConfig(
        solver="daqp", damping=DAMPING, nullspace_gain=NULLSPACE_GAIN, dt=DT, priority="strict"
    )
    q_ref = home(robot)
    Z = [POSTURE_GAIN * (q_ref - q) for q in pose.Q]
    return audit_steps(QPController(robot, cfg), pose, {}, z=Z)


def strict_pose_cases(robot: DHChain, pose: States) -> list[Case]:
    """``pose > posture, strict``: the pose task of :func:`pose_targets` (``pose.U`` (S, 6)) as
    stage 1 and the posture velocity ``z = K_p (q_ref − q)`` (``K_p = 1 /s``, ``q_ref`` =
    :func:`home`, the start configuration) as the ``z`` stage of a strict controller,
    ``QPController.step(q, v_prev, u, z)`` (``z`` computed outside the timed step like ``u``):
    compiled, and on the general path (hot path off)."""
    k_p = 1.0  # [1/s]
    q_ref = home(robot)
    cfg = ControllerConfig(
        solver="daqp", damping=DAMPING, nullspace_gain=NULLSPACE_GAIN, dt=DT, priority="strict"
    )
    ctrl = QPController(robot, cfg)
    if ctrl.engine == "numpy":
        return []
    general = with_hot_path(False, lambda: QPController(robot, cfg))
    Q, V, U = pose.rows()
    Z = [k_p * (q_ref - q) for q in Q]
    pc = time.perf_counter

    def block(step: Callable[..., Any]) -> Block:
        def run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
            for i in range(start, stop):
                q, v, u, z = Q[i], V[i], U[i], Z[i]
                t0 = pc()
                step(q, v, u, z)
                out[pos] = pc() - t0
                pos += 1

        return run

    name = "qp daqp pose > posture, strict"
    return [
        Case(f"{name}, compiled", robot.name, block(ctrl.step), {"path": ctrl.engine}),
        Case(f"{name}, general path", robot.name, block(general.step), {"path": "numpy"}),
    ]


def tasks_form_cases(
    robot: Any, states: States, rng: np.random.Generator, arm: str | None = None
) -> list[Case]:
    """The tasks form on the Panda as the README teaches it: one ``PoseTask`` (gain
    :data:`GAIN`) and one ``PostureTask`` toward the start configuration (gain
    :data:`POSTURE_GAIN`) kept for the whole run, the pose target of each state
    (:func:`pose_targets`, drawn from a copy of ``rng``) set by ``pose.set_target(T)`` inside
    the timed cycle, then ``QPController.step(q, v_prev, tasks=levels)``, the list kept:

    * ``weighted``: ``[pose, posture]`` with the posture weight :data:`POSTURE_COST` ² and
      ``λ`` = 1e-6 m, the QP of the peers' ``FrameTask`` + ``PostureTask``
      (:func:`mink_pose_posture`), compiled (a task program, :mod:`qpik.engine.tasks`);
    * ``strict``: ``[[pose], [posture]]``, compiled and on the general path (numpy);
    * the same strict step with proxqp and with osqp (the stages assembled by the kernel,
      solved from Python) and their general path;
    * ``with_target``: the strict step with a new ``PoseTask`` per cycle (value semantics,
      made outside the timed cycle), the program rebound to it.

    ``robot`` is the DH Panda, or (``arm`` ``"panda_urdf"``) the Panda from its URDF, on the DH
    Panda's states. Empty for another arm or without the compiled path."""
    from qpik.tasks import PoseTask, PostureTask

    if robot.name != "panda" and arm is None:
        return []
    arm = arm or robot.name
    rotations, _U6 = pose_targets(robot, states, copy.deepcopy(rng))
    compiled = QPController(robot, _config("daqp"))
    if compiled.tasks_engine == "numpy":
        return []
    general = with_hot_path(False, lambda: QPController(robot, _config("daqp")))
    Q, V, _U = states.rows()
    targets = []
    for r, x in zip(rotations, states.X, strict=True):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = r, x
        targets.append(T)
    pc = time.perf_counter

    def block(ctrl: QPController, strict: bool, kw: dict[str, Any]) -> Block:
        pose = PoseTask(targets[0], gain=GAIN)  # kept for the whole run, as in the README
        weight = 1.0 if strict else POSTURE_COST**2
        posture = PostureTask(states.Q[0], gain=POSTURE_GAIN, weight=weight)
        levels = [[pose], [posture]] if strict else [pose, posture]
        step, set_target = ctrl.step, pose.set_target

        def run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
            for i in range(start, stop):
                q, v, T = Q[i], V[i], targets[i]
                t0 = pc()
                set_target(T)
                step(q, v, tasks=levels, **kw)
                out[pos] = pc() - t0
                pos += 1

        return run

    def new_tasks(ctrl: QPController) -> Block:
        poses = [PoseTask(T, gain=GAIN) for T in targets]  # made outside the timed cycle
        posture = PostureTask(states.Q[0], gain=POSTURE_GAIN)

        def run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
            for i in range(start, stop):
                q, v, pose = Q[i], V[i], poses[i]
                t0 = pc()
                ctrl.step(q, v, tasks=[[pose], [posture]])
                out[pos] = pc() - t0
                pos += 1

        return run

    name = "qp daqp tasks PoseTask + PostureTask"
    path, numpy = {"path": "task program"}, {"path": "numpy"}
    cases = [
        Case(
            f"{name} (posture cost {POSTURE_COST:g}), weighted, set_target", arm,
            block(compiled, False, {"damping": 1e-6}), path,
        ),
        Case(f"{name}, strict, set_target", arm, block(compiled, True, {}), path),
        Case(f"{name}, strict, general path", arm, block(general, True, {}), numpy),
        Case(f"{name}, strict, with_target", arm, new_tasks(compiled), path),
    ]  # fmt: skip
    for solver in ("proxqp", "osqp"):
        if solver not in available_solvers() or arm != robot.name:
            continue
        other = QPController(robot, _config(solver))
        slow = with_hot_path(False, lambda s=solver: QPController(robot, _config(s)))
        label = f"qp {solver} tasks PoseTask + PostureTask, strict"
        cases.append(Case(f"{label}, compiled", arm, block(other, True, {}), {"path": solver}))
        cases.append(Case(f"{label}, general path", arm, block(slow, True, {}), numpy))
    return cases


def pose_targets(
    robot: DHChain, states: States, rng: np.random.Generator
) -> tuple[list[np.ndarray], np.ndarray]:
    """Pose targets of the pose-task cases: the state's position target and the tool's current
    orientation turned by a seeded rotation (rotation vector ~ :data:`POSE_TURN` rad per axis);
    and ``u = K [x* − x; rotvec(R* Rᵀ)]`` (S, 6) [m/s, rad/s], the pose error of
    docs/design.md §10."""
    from scipy.spatial.transform import Rotation

    rotations, U6 = [], np.empty((states.Q.shape[0], 6))
    for i, q in enumerate(states.Q):
        T = robot.transform(q)
        target = T[:3, :3] @ Rotation.from_rotvec(rng.normal(size=3) * POSE_TURN).as_matrix()
        rotations.append(target)
        turn = Rotation.from_matrix(target @ T[:3, :3].T).as_rotvec()
        U6[i] = GAIN * np.concatenate([states.X[i] - T[:3, 3], turn])
    return rotations, U6


def mink_pose_block(
    robot: DHChain, states: States, rotations: list[np.ndarray], info: dict[str, Any]
) -> Block:
    """mink's step on the pose task: ``FrameTask`` with position and orientation cost 1, the
    targets of :func:`pose_targets`, the limits of :func:`mink_setup`. A step whose QP daqp
    does not solve (mink raises ``NoSolutionFound``) is timed all the same and counted in
    ``info["failed_steps"]``."""
    mink, configuration, _task, limits = mink_setup(robot)
    failed = mink.exceptions.NoSolutionFound
    info["failed_steps"] = 0
    task = mink.FrameTask("ee", "site", position_cost=1.0, orientation_cost=1.0, gain=GAIN * DT)
    Q, _V, _U = states.rows()
    targets = [
        mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(r), x)
        for r, x in zip(rotations, states.X, strict=True)
    ]
    solve, update, set_target = mink.solve_ik, configuration.update, task.set_target
    tasks = [task]
    pc = time.perf_counter

    def run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
        for i in range(start, stop):
            q, target = Q[i], targets[i]
            t0 = pc()
            try:
                update(q)
                set_target(target)
                solve(configuration, tasks, DT, "daqp", damping=1e-12, limits=limits)
            except failed:
                info["failed_steps"] += 1
            out[pos] = pc() - t0
            pos += 1

    return run


# ---------------------------------------------------------------------------- mink
def target_rotations(robot: DHChain, states: States) -> list[np.ndarray]:
    """The end effector's own orientation at each state: the peers' ``FrameTask`` error is the
    SE(3) logarithm, whose linear part is the plain position error only when the target has
    the current orientation; with these targets their task is ``u = K (x_t − x)`` up to the
    first-order coupling of the SE(3) log's Jacobian (relative ``O(‖x_t − x‖ / reach)``)."""
    return [robot.transform(q)[:3, :3] for q in states.Q]


def mink_setup(robot: DHChain) -> tuple[Any, Any, Any, list[Any]]:
    """``(mink, configuration, FrameTask on site ee, [ConfigurationLimit, VelocityLimit])``."""
    try:
        import mink
    except ImportError as exc:
        raise MissingDependencyError("the mink case needs `pip install 'qpik[mink]'`") from exc
    from qpik.robots.mjcf import joint_names, load_model

    model = load_model(robot)
    configuration = mink.Configuration(model)
    task = mink.FrameTask("ee", "site", position_cost=1.0, orientation_cost=0.0, gain=GAIN * DT)
    velocities = {
        nm: float(v) for nm, v in zip(joint_names(robot), robot.limits.v_max, strict=True)
    }
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, velocities)]
    return mink, configuration, task, limits


def mink_block(robot: DHChain, states: States) -> Block:
    """Time mink's whole step: ``update(q)``, ``set_target``, ``solve_ik`` (module doc)."""
    mink, configuration, task, limits = mink_setup(robot)
    Q, _V, _U = states.rows()
    targets = [
        mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(r), x)
        for r, x in zip(target_rotations(robot, states), states.X, strict=True)
    ]
    solve, update, set_target = mink.solve_ik, configuration.update, task.set_target
    tasks = [task]
    pc = time.perf_counter

    def run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
        for i in range(start, stop):
            q, target = Q[i], targets[i]
            t0 = pc()
            update(q)
            set_target(target)
            solve(configuration, tasks, DT, "daqp", damping=1e-12, limits=limits)
            out[pos] = pc() - t0
            pos += 1

    return run


# ---------------------------------------------------------------------------- pink
def pink_model(robot: DHChain) -> Any:
    """A Pinocchio model of ``robot`` (Pinocchio's MJCF loader on :func:`qpik.robots.mjcf.to_mjcf`,
    frame ``ee``), with ``velocityLimit = v_max``; position limits come from the MJCF ranges."""
    try:
        import pinocchio as pin
    except ImportError as exc:
        raise MissingDependencyError("the pink case needs `pip install 'qpik[pink]'`") from exc
    from qpik.robots.mjcf import to_mjcf

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{robot.name}.xml"
        path.write_text(to_mjcf(robot))
        model = pin.buildModelFromMJCF(str(path))
    model.velocityLimit[:] = robot.limits.v_max
    return model


def pink_setup(robot: DHChain, q: np.ndarray) -> tuple[Any, Any, Any, list[Any]]:
    """``(pink, configuration at q, FrameTask on ee, [ConfigurationLimit, VelocityLimit])``."""
    try:
        import pink
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask
    except ImportError as exc:
        raise MissingDependencyError("the pink case needs `pip install 'qpik[pink]'`") from exc
    model = pink_model(robot)
    configuration = pink.Configuration(model, model.createData(), q)
    task = FrameTask("ee", position_cost=1.0, orientation_cost=0.0, gain=GAIN * DT)
    return pink, configuration, task, [ConfigurationLimit(model), VelocityLimit(model)]


def pink_block(robot: DHChain, states: States) -> Block:
    """Time pink's whole step: ``update(q)``, ``set_target``, ``solve_ik`` (module doc)."""
    import pinocchio as pin

    Q, _V, _U = states.rows()
    pink, configuration, task, limits = pink_setup(robot, Q[0])
    targets = [
        pin.SE3(r, x) for r, x in zip(target_rotations(robot, states), states.X, strict=True)
    ]
    solve, update, set_target = pink.solve_ik, configuration.update, task.set_target
    tasks = [task]
    pc = time.perf_counter

    def run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
        for i in range(start, stop):
            q, target = Q[i], targets[i]
            t0 = pc()
            update(q)
            set_target(target)
            solve(configuration, tasks, DT, "daqp", damping=1e-12, limits=limits)
            out[pos] = pc() - t0
            pos += 1

    return run


# ---------------------------------------------------------------------------- pose + posture
POSTURE_GAIN = 1.0  # K_p of the posture velocity z = K_p (q_ref − q) [1/s]
POSTURE_COST = 1e-3  # the peers' PostureTask cost [cost]/[rad], against 1 [cost]/[m], [cost]/[rad]
LIMIT_GAIN = 0.95  # the peers' ConfigurationLimit gain (mink's default; pink's is 0.5) [1]


@dataclass(frozen=True)
class PeerPoseStep:
    """A peer's ``FrameTask`` (position and orientation cost 1) + ``PostureTask`` step.

    ``target(R, x)`` builds the peer's SE(3) target from a rotation (3, 3) and a position (3,)
    [m] (outside the timed part); ``step(q, target)`` is its whole step at ``q`` (n,) [rad]
    (configuration update, frame target, errors, Jacobians, QP with daqp) and returns
    ``v`` (n,) [rad/s]; it raises ``failure`` when daqp finds no solution.
    """

    target: Callable[[np.ndarray, np.ndarray], Any]
    step: Callable[[np.ndarray, Any], np.ndarray]
    failure: type[Exception]


def mink_pose_posture(robot: DHChain, q_ref: np.ndarray) -> PeerPoseStep:
    """mink's pose + posture step on the MJCF of :func:`mink_setup`.

    Its QP (``Δq = v dt``): ``min ‖J Δq + K dt e‖² + c_p² ‖Δq − K_p dt (q_ref − q)‖² + 1e-12 ‖Δq‖²``
    under ``ConfigurationLimit`` (gain :data:`LIMIT_GAIN`) and ``VelocityLimit``; ``e`` is the
    SE(3) log of the pose error, ``K`` = :data:`GAIN`, ``K_p`` = :data:`POSTURE_GAIN`,
    ``c_p`` = :data:`POSTURE_COST`: the posture is a weighted cost, ``c_p² = 1e-6`` of the
    pose's, which makes the pose task nearly strict (the pose residual the posture causes is
    ~``c_p² / σ²`` of the posture velocity, ``σ`` a singular value of ``J``).
    """
    mink, configuration, _task, _limits = mink_setup(robot)
    from qpik.robots.mjcf import joint_names

    model = configuration.model
    frame = mink.FrameTask("ee", "site", position_cost=1.0, orientation_cost=1.0, gain=GAIN * DT)
    posture = mink.PostureTask(model, cost=POSTURE_COST, gain=POSTURE_GAIN * DT)
    posture.set_target(q_ref)
    velocities = {
        nm: float(v) for nm, v in zip(joint_names(robot), robot.limits.v_max, strict=True)
    }
    limits = [
        mink.ConfigurationLimit(model, gain=LIMIT_GAIN),
        mink.VelocityLimit(model, velocities),
    ]
    tasks = [frame, posture]

    def step(q: np.ndarray, target: Any) -> np.ndarray:
        configuration.update(q)
        frame.set_target(target)
        return mink.solve_ik(configuration, tasks, DT, "daqp", damping=1e-12, limits=limits)

    def target(R: np.ndarray, x: np.ndarray) -> Any:
        return mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), x)

    return PeerPoseStep(target, step, mink.exceptions.NoSolutionFound)


def pink_pose_posture(robot: DHChain, q_ref: np.ndarray) -> PeerPoseStep:
    """pink's pose + posture step on the Pinocchio model of :func:`pink_model`: the QP of
    :func:`mink_pose_posture` (same costs, gains, limits and damping)."""
    pink, configuration, _task, _limits = pink_setup(robot, q_ref)
    import pinocchio as pin
    from pink.exceptions import NoSolutionFound
    from pink.limits import ConfigurationLimit, VelocityLimit
    from pink.tasks import FrameTask, PostureTask

    model = configuration.model
    frame = FrameTask("ee", position_cost=1.0, orientation_cost=1.0, gain=GAIN * DT)
    posture = PostureTask(cost=POSTURE_COST, gain=POSTURE_GAIN * DT)
    posture.set_target(q_ref)
    limits = [ConfigurationLimit(model, config_limit_gain=LIMIT_GAIN), VelocityLimit(model)]
    tasks = [frame, posture]

    def step(q: np.ndarray, target: Any) -> np.ndarray:
        configuration.update(q)
        frame.set_target(target)
        return pink.solve_ik(configuration, tasks, DT, "daqp", damping=1e-12, limits=limits)

    return PeerPoseStep(pin.SE3, step, NoSolutionFound)


def peer_pose_block(
    peer: PeerPoseStep, states: States, rotations: list[np.ndarray], info: dict[str, Any]
) -> Block:
    """Time ``peer.step`` on the pose targets ``(rotations[i], states.X[i])`` of
    :func:`pose_targets`; a step without a solution is timed all the same and counted in
    ``info["failed_steps"]``."""
    Q, _V, _U = states.rows()
    targets = [peer.target(r, x) for r, x in zip(rotations, states.X, strict=True)]
    step, failed = peer.step, peer.failure
    info["failed_steps"] = 0
    pc = time.perf_counter

    def run(start: int, stop: int, out: np.ndarray, pos: int) -> None:
        for i in range(start, stop):
            q, target = Q[i], targets[i]
            t0 = pc()
            try:
                step(q, target)
            except failed:
                info["failed_steps"] += 1
            out[pos] = pc() - t0
            pos += 1

    return run


def peer_cases(
    robot: DHChain, states: States, rotations: list[np.ndarray] | None = None
) -> tuple[list[Case], list[str]]:
    """The mink and pink cases (skipped, with a note, when not installed); given the pose
    targets' ``rotations`` (:func:`pose_targets`), also their ``FrameTask`` + ``PostureTask``
    cases (:func:`mink_pose_posture`, :func:`pink_pose_posture`), posture target ``states.Q[0]``
    (the start configuration)."""
    cases, notes = [], []
    for name, make in (("mink", mink_block), ("pink", pink_block)):
        try:
            cases.append(Case(f"{name} solve_ik daqp", robot.name, make(robot, states)))
        except MissingDependencyError as exc:
            notes.append(f"{name} skipped: {exc}")
    if rotations is None:
        return cases, notes
    for name, pose_posture in (("mink", mink_pose_posture), ("pink", pink_pose_posture)):
        try:
            peer = pose_posture(robot, states.Q[0])
        except MissingDependencyError as exc:
            notes.append(f"{name} FrameTask + PostureTask skipped: {exc}")
            continue
        info: dict[str, Any] = {"posture_cost": POSTURE_COST, "posture_gain_per_s": POSTURE_GAIN}
        block = peer_pose_block(peer, states, rotations, info)
        cases.append(Case(f"{name} FrameTask + PostureTask daqp", robot.name, block, info))
    return cases, notes


# ============================================================================ timing
def stats(seconds: np.ndarray) -> dict[str, float]:
    """Median, p99, p99.9 and mean [µs] of per-call times [s]."""
    us = np.asarray(seconds) * 1e6
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "p999_us": float(np.percentile(us, 99.9)),
        "mean_us": float(np.mean(us)),
        "n": int(us.size),
    }


def timer_floor(calls: int = 20_000) -> float:
    """Median of an empty timed call [µs]."""
    pc = time.perf_counter
    t = np.empty(calls)
    for i in range(calls):
        t0 = pc()
        t[i] = pc() - t0
    return float(np.median(t) * 1e6)


FIRST = "first call"
"""Key of each case's first-call times in :func:`interleave`'s result (``"<key>/first call"``)."""


def interleave(
    cases: list[Case], n_states: int, steps: int, block: int, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """Run every case on the same blocks of states, a shuffled case order in each round.

    In each round a case first steps once on the state before its block, timed apart (key
    ``"<arm>/<case>/first call"``, one per round): the other cases (and the collection between
    rounds) have just evicted its code and data from the caches, so this step measures a cold
    call, not the steady loop. Its timed steps (``"<arm>/<case>"``) follow."""
    times = {id(c): np.empty(steps) for c in cases}
    rounds = -(-steps // block)
    first = {id(c): np.empty(rounds) for c in cases}
    for c in cases:  # warm-up: compile, load caches, set solvers up
        c.run(0, min(block, n_states), np.empty(block), 0)
    gc.collect()
    gc.disable()
    try:
        for r in range(rounds):
            start = (r * block) % (n_states - block + 1)
            count = min(block, steps - r * block)
            before = max(start - 1, 0)
            for i in rng.permutation(len(cases)):
                c = cases[i]
                c.run(before, before + 1, first[id(c)], r)
                c.run(start, start + count, times[id(c)], r * block)
            gc.collect()
    finally:
        gc.enable()
    out = {f"{c.arm}/{c.name}": times[id(c)] for c in cases}
    return out | {f"{c.arm}/{c.name}/{FIRST}": first[id(c)] for c in cases}


# ============================================================================ the URDF model
PANDA_URDF_TIP = "panda_hand"  # the flange turned by -45° about its axis


def panda_from_urdf(panda: DHChain) -> Any:
    """The Panda from example-robot-data's URDF (``panda_description/urdf/panda.urdf``), tip
    :data:`PANDA_URDF_TIP`, with the acceleration and jerk limits of the DH ``panda`` (URDF has
    none): a :class:`~qpik.robots.TreeChain` with the DH Panda's tip positions, Jacobians and
    position and velocity limits.

    Raises
    ------
    MissingDependencyError
        If example-robot-data is not installed.
    """
    from importlib import metadata

    from qpik.robots import from_urdf

    try:
        files = metadata.files("example-robot-data") or []
    except metadata.PackageNotFoundError:
        files = []
    found = [f for f in files if str(f).endswith("panda_description/urdf/panda.urdf")]
    if not found:
        raise MissingDependencyError(
            "the Panda URDF comes with example-robot-data: `pip install example-robot-data`"
        )
    lim = panda.limits
    return from_urdf(Path(str(found[0].locate())), PANDA_URDF_TIP, a_max=lim.a_max, j_max=lim.j_max)


def urdf_cases(
    robot: DHChain, states: States, rng: np.random.Generator, notes: list[str]
) -> list[Case]:
    """On the Panda, the same arm from its URDF (:func:`panda_from_urdf`, arm ``panda_urdf``),
    on the DH Panda's states (the same positions, so the same closed loop): ``dls``,
    ``qp daqp fast`` (position), the same on the numpy path, and the 6-row pose task through
    ``QPController.step`` with the 6-row twist, compiled (targets of :func:`pose_targets`).
    Empty for another arm; a note when the URDF cannot be loaded."""
    if robot.name != "panda":
        return []
    try:
        urdf = panda_from_urdf(robot)
    except MissingDependencyError as exc:
        notes.append(f"panda_urdf skipped: {exc}")
        return []
    arm = "panda_urdf"
    tasks_rng = copy.deepcopy(rng)
    dls = DLSController(urdf, _config("daqp"))
    ctrl = QPController(urdf, _config("daqp"))
    general = with_hot_path(False, lambda: QPController(urdf, _config("daqp")))
    backend = ctrl.engine if ctrl.engine != "numpy" else "general"
    cases = [
        Case("dls", arm, controller_block(dls, states), {"hot": dls.engine != "numpy"}),
        Case("qp daqp fast", arm, controller_block(ctrl, states), {"path": backend}),
        Case("qp daqp fast, numpy path", arm, controller_block(general, states), {"path": "numpy"}),
    ]
    if ctrl.engine != "numpy":
        _rotations, U6 = pose_targets(urdf, states, rng)
        pose = States(states.Q, states.V, U6, states.X, 0.0)
        block = general_block(ctrl.step, pose, {})
        cases.append(Case("qp daqp pose task (6 rows), compiled", arm, block, {"path": backend}))
    cases += tasks_form_cases(urdf, states, tasks_rng, arm)  # the pose case's draw
    return cases


# ============================================================================ procedures
def cold_start_inputs(robot: DHChain) -> tuple[np.ndarray, np.ndarray]:
    """``(q_home, x_start)``: the scenario's for the paper arm; for another arm ``home(robot)``
    and a start 0.1 of the reach away along ``+x`` (a straight line the Panda can follow)."""
    from qpik.sim.scenario import load_scenario

    sc = load_scenario()
    if robot.name == "paper_arm":
        return np.asarray(sc.cold_start.q_home, float), np.asarray(sc.trajectory.start, float)
    q = home(robot)
    return q, robot.position(q) + np.array([0.1 * reach(robot), 0.0, 0.0])


def time_static(robot: DHChain, runs: int) -> dict[str, Any]:
    """The paper's static cold start, whole procedure [ms]."""
    from qpik.cold_start import static_cold_start
    from qpik.sim.scenario import load_scenario

    opts = load_scenario().cold_start
    q_home, x_start = cold_start_inputs(robot)
    t = np.empty(runs)
    for i in range(runs):
        t0 = time.perf_counter()
        res = static_cold_start(
            robot,
            q_home,
            x_start,
            damping=opts.static_damping,
            nullspace_gain=opts.static_nullspace_gain,
            tolerance=opts.tolerance,
            max_iterations=opts.max_iterations,
        )
        t[i] = time.perf_counter() - t0
    s = stats(t)
    return {**s, "iterations": res.iterations, "status": res.status.value}


def time_motion(robot: DHChain, runs: int) -> dict[str, Any]:
    """The motion cold start: compute time per simulated second [ms/s], after one untimed run
    (which compiles the planner's kernels, or loads them from numba's cache)."""
    from qpik.cold_start import cold_start
    from qpik.sim.scenario import load_scenario

    opts = load_scenario().cold_start
    q_home, x_start = cold_start_inputs(robot)
    cold_start(robot, q_home, x_start, mode="motion", options=opts)  # warm-up
    per_second, durations = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        res = cold_start(robot, q_home, x_start, mode="motion", options=opts)
        wall = time.perf_counter() - t0
        per_second.append(wall / res.duration)
        durations.append(res.duration)
    return {
        "median_ms_per_s": float(np.median(per_second) * 1e3),
        "max_ms_per_s": float(np.max(per_second) * 1e3),
        "simulated_s": float(np.median(durations)),
        "steps": round(float(np.median(durations)) / DT),
        "status": res.status.value,
        "runs": runs,
    }


def time_batch(robot: DHChain, reps: int, rng: np.random.Generator) -> dict[str, Any]:
    """:func:`qpik.batch.batch_dls_step` per arm at N = :data:`BATCH_N` [µs], per backend; on
    the Panda also :func:`qpik.batch.batch_pose_dls_step` (the 6-row pose closed form, twists
    ``U`` (N, 6)), keys ``"pose, <backend>"``."""
    from qpik.batch import batch_dls_step, batch_pose_dls_step

    lim = robot.limits
    Q = rng.uniform(np.maximum(lim.q_min, -np.pi), np.minimum(lim.q_max, np.pi), (BATCH_N, robot.n))
    U = rng.normal(scale=0.05, size=(BATCH_N, 3))  # [m/s]
    Z = rng.normal(scale=0.1, size=(BATCH_N, robot.n))  # [rad/s]
    out = {
        label: {**b, "form": "closed form"}
        for label, b in _time_batch_call(batch_dls_step, (robot, Q, U, DAMPING, Z), reps).items()
    }
    if robot.name == "panda":
        U6 = np.hstack([U, rng.normal(scale=0.1, size=(BATCH_N, 3))])  # [m/s; rad/s]
        timed = _time_batch_call(batch_pose_dls_step, (robot, Q, U6, DAMPING, Z), reps)
        out.update({f"pose, {k}": {**b, "form": "pose closed form"} for k, b in timed.items()})
    return out


def _time_batch_call(fn: Callable[..., Any], args: tuple, reps: int) -> dict[str, Any]:
    """Median of ``fn(*args, backend=...)`` per arm [µs], for numba on every thread and on one,
    and numpy (a fifth of the calls)."""
    from qpik.batch import available_backends

    out: dict[str, Any] = {}
    variants: list[tuple[str, str, int | None]] = [("numpy", "numpy", None)]
    if "numba" in available_backends():
        import numba

        threads = numba.config.NUMBA_NUM_THREADS
        variants = [
            ("numba", f"numba, {threads} threads", threads),
            ("numba", "numba, 1 thread", 1),
            ("numpy", "numpy", None),
        ]
    for backend, label, nthreads in variants:
        if nthreads is not None:
            import numba

            numba.set_num_threads(nthreads)
        fn(*args, backend=backend)  # warm-up
        t = np.empty(reps if backend == "numba" else max(2, reps // 5))
        for i in range(t.size):
            t0 = time.perf_counter()
            fn(*args, backend=backend)
            t[i] = time.perf_counter() - t0
        out[label] = {"per_arm_us": float(np.median(t) / BATCH_N * 1e6), "calls": int(t.size)}
    if "numba" in available_backends():
        import numba

        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return out


# ============================================================================ profile
def _interleaved_medians(parts: dict[str, Callable[[int], Any]], m: int) -> dict[str, float]:
    """Median [µs] of each ``parts[name](i)`` timed alone over ``i = 0 .. m - 1``, the parts
    taking turns on blocks of :data:`BLOCK` states (as :func:`interleave`), so that what else
    runs on the machine meets every part alike."""
    pc = time.perf_counter
    times = {name: np.empty(m) for name in parts}
    for start in range(0, m, BLOCK):
        for name, fn in parts.items():
            t = times[name]
            for i in range(start, min(start + BLOCK, m)):
                t0 = pc()
                fn(i)
                t[i] = pc() - t0
    return {name: float(np.median(t) * 1e6) for name, t in times.items()}


def profile_hot_step(robot: DHChain, states: States, calls: int) -> dict[str, float]:
    """Where the hot daqp step's time goes [µs, medians], by timing its parts separately on the
    same states, interleaved (the parts run inside one compiled kernel in the real step):

    ``python_call``: ``QPController.step`` → ``QPHotPath.step`` → an empty kernel of the same
    signature, i.e. the Python calls, argument dispatch and result object; ``kinematics``:
    ``fk_jac_grad`` (FK + J + ∇w) through a 3-argument kernel; ``build``: the whole build
    kernel (checks, kinematics, box, QP, ratio); ``daqp_kernel``: build + daqp + finish;
    ``daqp_c_solve``: daqp's own ``solve_time`` of ``daqp_solve`` (its profiling timer);
    ``step``: the real ``QPController.step``; ``dls_step`` and ``dls_kernel``: the closed
    form's step and its kernel alone. The ``general_*`` keys: :func:`profile_general_step`.
    """
    from qpik.compiled import daqp_direct, step_kernels

    ctrl = QPController(robot, _config("daqp"))
    hot = ctrl._hot
    dls = DLSController(robot, _config("daqp"))
    if hot is None or hot.backend != "daqp-direct" or dls.engine == "numpy":
        return {}
    Q, V, U = states.rows()
    E = step_kernels.EMPTY
    out = np.empty(hot.out_size)
    kin = CompiledKinematics(robot)
    lam, k, ws, handles = DAMPING, NULLSPACE_GAIN, hot.ws, hot._handles
    build, fused = step_kernels.qp_build_kernel, daqp_direct.qp_daqp_kernel
    dls_kernel, dls_ws = step_kernels.dls_hot_kernel, dls._hot.ws
    solve_time = handles.view(np.float64)[8 + 6 :]  # DAQPResult.solve_time [s]
    m = min(calls, len(Q))
    parts: dict[str, Callable[[int], Any]] = {
        "step": lambda i: ctrl.step(Q[i], V[i], U[i]),
        "daqp_kernel": lambda i: fused(Q[i], V[i], U[i], E, E, lam, k, ws, out, handles),
        "build": lambda i: build(Q[i], V[i], U[i], E, E, lam, k, ws, out),
        "kinematics": lambda i: kin.update(Q[i]),
        "dls_step": lambda i: dls.step(Q[i], V[i], U[i]),
        "dls_kernel": lambda i: dls_kernel(Q[i], V[i], U[i], E, lam, k, dls_ws, out),
    }
    res = _interleaved_medians(parts, m)
    c_times = np.empty(m)
    for i in range(m):
        fused(Q[i], V[i], U[i], E, E, lam, k, ws, out, handles)
        c_times[i] = solve_time[0]
    res["daqp_c_solve"] = float(np.median(c_times) * 1e6)
    res["python_call"] = res["step"] - res["daqp_kernel"]
    res["daqp_update_and_solve"] = res["daqp_kernel"] - res["build"]
    res["dls_python_call"] = res["dls_step"] - res["dls_kernel"]
    return res | profile_general_step(robot, states, calls)


def profile_general_step(robot: DHChain, states: States, calls: int) -> dict[str, float]:
    """The general-form step's parts [µs, medians]: on the paper arm the task-scaling step of
    :func:`general_form_cases`, on another arm the pose task (``u`` with the angular velocity
    ``K`` · :data:`POSE_TURN` about each axis): ``general_step``: ``QPController.step``;
    ``general_hot_step``: the hot path's ``step_general`` (no controller dispatch);
    ``general_kernel``: the fused kernel alone; ``general_python_call``: ``general_step`` −
    ``general_kernel`` (the controller's dispatch, the argument checks, the buffer lookup,
    ``np.empty``, the kernel's argument dispatch, the result object)."""
    from qpik.compiled import step_kernels

    ctrl = QPController(robot, _config("daqp"))
    hot = ctrl._hot
    if hot is None or hot.backend != "daqp-direct":
        return {}
    Q, V, U = states.rows()
    E, no_W = step_kernels.EMPTY, np.zeros((0, 0))
    if robot.name == "paper_arm":
        kw: dict[str, Any] = {"u_scalable": FEED_FORWARD, "nullspace_gain": 10.0}
        u_s, k = FEED_FORWARD, 10.0
    else:
        U = [np.concatenate([u, np.full(3, GAIN * POSE_TURN)]) for u in U]
        kw, u_s, k = {}, E, NULLSPACE_GAIN
    hot.step_general(Q[0], V[0], U[0], **kw)  # sets the general step up
    general = hot._general
    gws, handles = general.buffers(U[0].shape[0], 0)
    kernel, no_G, ws = general.kernel, np.zeros((0, robot.n)), hot.ws
    out = np.empty(hot.out_size)
    m = min(calls, len(Q))
    parts: dict[str, Callable[[int], Any]] = {
        "general_step": lambda i: ctrl.step(Q[i], V[i], U[i], **kw),
        "general_hot_step": lambda i: hot.step_general(Q[i], V[i], U[i], **kw),
        "general_kernel": lambda i: kernel(
            Q[i], V[i], U[i], E, E, u_s, no_W, no_G, E, DAMPING, k, ws, out, gws, handles
        ),
    }
    res = _interleaved_medians(parts, m)
    res["general_python_call"] = res["general_step"] - res["general_kernel"]
    return res


# ============================================================================ machine
def machine() -> dict[str, Any]:
    """What the numbers were measured on (CPU, Python, numpy/BLAS, numba, solver versions)."""
    import importlib.metadata as md

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    blas: Any = None
    try:
        cfg = np.show_config(mode="dicts")
        blas = cfg.get("Build Dependencies", {}).get("blas") if isinstance(cfg, dict) else None
    except (TypeError, ValueError):  # older numpy: no dict mode
        blas = None
    versions = {}
    for pkg in ("numpy", "numba", "daqp", "proxsuite", "osqp", "qpsolvers", "mink", "mujoco"):
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            versions[pkg] = None
    for pkg in ("pin-pink", "pin"):
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            versions[pkg] = None
    return {
        "cpu": cpu,
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "blas": blas,
        "versions": versions,
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "numba_threads": _numba_threads(),
    }


def _numba_threads() -> int | None:
    try:
        import numba
    except ImportError:
        return None
    return int(numba.config.NUMBA_NUM_THREADS)


# ============================================================================ report
def _fmt(x: float | None, digits: int = 3) -> str:
    if x is None or not np.isfinite(x):
        return "–"
    return f"{x:.{digits}g}" if abs(x) < 1000 else f"{x:.0f}"


def tables(result: dict[str, Any]) -> str:
    """The markdown report: per-step latency (µs, ratio to ``dls``), procedures, batch."""
    lines = [
        "Per-step latency [µs] (median, p99, p99.9 over the timed steps; × dls = median / the "
        "closed-form step's median, × qp = median / the plain daqp QP step's median, same arm, "
        "same run; first call = median of each block's first step, just after the other cases "
        "ran, timed apart)",
        "",
        "| arm | case | median | p99 | p99.9 | × dls | × qp | p99 / median | first call | steps |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for key, s in result["steps"].items():
        arm, case = key.split("/", 1)
        lines.append(
            f"| {arm} | {case} | {_fmt(s['median_us'])} | {_fmt(s['p99_us'])} | "
            f"{_fmt(s['p999_us'])} | {_fmt(s['ratio_to_dls'])} | {_fmt(s['ratio_to_qp'])} | "
            f"{_fmt(s['p99_us'] / s['median_us'])} | {_fmt(s.get('first_call_median_us'))} | "
            f"{s['n']} |"
        )
    lines += [
        "",
        "| arm | procedure | median | p99 / max | unit | runs | note |",
        "| --- | --- | ---: | ---: | --- | ---: | --- |",
    ]
    for arm, p in result["procedures"].items():
        st, mo = p["static"], p["motion"]
        lines.append(
            f"| {arm} | static cold start (whole procedure) | {_fmt(st['median_us'] / 1e3)} | "
            f"{_fmt(st['p99_us'] / 1e3)} | ms | {st['n']} | {st['iterations']} iterations, "
            f"{st['status']} |"
        )
        lines.append(
            f"| {arm} | motion cold start, compute per simulated second | "
            f"{_fmt(mo['median_ms_per_s'])} | {_fmt(mo['max_ms_per_s'])} | ms/s | {mo['runs']} | "
            f"{mo['simulated_s']:.3f} s simulated ({mo['steps']} steps), {mo['status']} |"
        )
        for label, b in p["batch"].items():
            lines.append(
                f"| {arm} | batched {b['form']}, N = {BATCH_N:,}, {label.removeprefix('pose, ')} | "
                f"{_fmt(b['per_arm_us'])} | – | µs/arm | {b['calls']} | |"
            )
    labels = {
        "step": "`QPController.step`, whole",
        "python_call": "Python: `step` → hot step → kernel call, `np.empty`, result object",
        "build": "kernel: dispatch + checks + FK/J/∇w + box + QP assembly + ratio",
        "kinematics": "of which FK + J + ∇w (`CompiledKinematics.update`, with its dispatch)",
        "daqp_update_and_solve": "kernel: daqp `update_ldp` + `solve` + finish",
        "daqp_c_solve": "of which daqp's own `solve_time` (its profiling timer)",
    }
    arms = [a for a, p in result["procedures"].items() if p.get("profile")]
    if arms:
        title = "Where the plain daqp QP step's time goes [µs, medians, parts timed alone]"
        lines += ["", title, ""]
        lines += ["| part | " + " | ".join(arms) + " |", "| --- |" + " ---: |" * len(arms)]
        for key, label in labels.items():
            row = [_fmt(result["procedures"][a]["profile"][key]) for a in arms]
            lines.append(f"| {label} | " + " | ".join(row) + " |")
    return "\n".join(lines + targets_table(result)) + "\n"


#: the tasks form's cases of the targets table
WEIGHTED = (
    f"qp daqp tasks PoseTask + PostureTask (posture cost {POSTURE_COST:g}), weighted, set_target"
)
STRICT = "qp daqp tasks PoseTask + PostureTask, strict, set_target"


def targets_table(result: dict[str, Any]) -> list[str]:
    """The tasks form's figures against its targets: the documented cycle (``set_target`` +
    ``step(tasks=...)``, weighted, the peers' QP) median, its ratio to mink's and pink's
    ``FrameTask`` + ``PostureTask`` cycle (the DH Panda's MJCF / Pinocchio model: the same arm),
    strict over weighted, the 6-row ``u`` form over the strict tasks step, p99 / median."""
    steps = result["steps"]
    rows = []
    mink = steps.get("panda/mink FrameTask + PostureTask daqp", {}).get("median_us")
    pink = steps.get("panda/pink FrameTask + PostureTask daqp", {}).get("median_us")
    for arm in ("panda", "panda_urdf"):
        w, st = steps.get(f"{arm}/{WEIGHTED}"), steps.get(f"{arm}/{STRICT}")
        u6 = steps.get(f"{arm}/qp daqp pose task (6 rows), compiled")
        if w is None or st is None:
            continue
        wm, sm = w["median_us"], st["median_us"]
        tail = max(w["p99_us"] / wm, st["p99_us"] / sm)

        def check(value: float | None, ok: bool | None) -> str:
            return "–" if value is None else f"{_fmt(value)} {'✓' if ok else '✗'}"

        rows += [
            f"| {arm} | weighted cycle, median [µs] (≤ 10) | {check(wm, wm <= 10)} |",
            f"| {arm} | mink's cycle / weighted (≥ 8) | "
            f"{check(mink / wm if mink else None, mink and mink / wm >= 8)} |",
            f"| {arm} | pink's cycle / weighted (≥ 8) | "
            f"{check(pink / wm if pink else None, pink and pink / wm >= 8)} |",
            f"| {arm} | strict / weighted (≤ 2.5) | {check(sm / wm, sm / wm <= 2.5)} |",
            f"| {arm} | 6-row u form / strict tasks step | "
            f"{_fmt(u6['median_us'] / sm) if u6 else '–'} |",
            f"| {arm} | p99 / median, weighted and strict (≤ 3) | {check(tail, tail <= 3)} |",
        ]
    if not rows:
        return []
    head = "The tasks form against its targets (same run; mink and pink on the DH Panda's models)"
    return ["", head, "", "| arm | figure | value |", "| --- | --- | ---: |", *rows]


# ============================================================================ run
def run(out_dir: str | Path, quick: bool = False, steps: int | None = None, **_: Any) -> dict:
    """Run the benchmark; write ``OUT/bench_step.json`` and ``OUT/bench_step.md``.

    Parameters
    ----------
    out_dir : path
        Output folder (created).
    quick : bool
        A short run for CI (:data:`QUICK_STEPS` steps per case, few procedure runs).
    steps : int, optional
        Timed steps per case (default :data:`FULL_STEPS`, or :data:`QUICK_STEPS` if ``quick``).
    """
    t_start = time.perf_counter()
    steps = int(steps) if steps is not None else (QUICK_STEPS if quick else FULL_STEPS)
    if steps < 1:
        raise InvalidInputError(f"steps must be an integer >= 1, got {steps}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    block = min(50 if quick else BLOCK, steps)
    rng = np.random.default_rng(SEED)
    result: dict[str, Any] = {
        "command": "qpik bench" + (" --quick" if quick else "") + f" --steps {steps}",
        "machine": machine(),
        "settings": {
            "dt_s": DT,
            "gain_per_s": GAIN,
            "damping_m": DAMPING,
            "nullspace_gain": NULLSPACE_GAIN,
            "steps_per_case": steps,
            "block": block,
            "batch_n": BATCH_N,
            "quick": quick,
        },
        "timer_floor_us": timer_floor(),
        "arms": {},
        "notes": [],
    }
    cases: list[Case] = []
    lengths = []
    for name in ARMS:
        robot = BUILTIN[name]()
        n_states = max(steps, 2 * block) if quick else max(steps, HOLD * 4)
        states = closed_loop_states(robot, min(n_states, 20_000), rng)
        pose_rng = copy.deepcopy(rng)  # the Panda's general-form cases draw pose_targets first
        arm_cases = qpik_cases(robot, states) + general_form_cases(robot, states, rng)
        arm_cases += tasks_form_cases(robot, states, pose_rng)
        rotations = pose_targets(robot, states, pose_rng)[0] if name == "panda" else None
        peers, notes = peer_cases(robot, states, rotations)
        result["notes"] += notes
        cases += arm_cases + peers
        cases += urdf_cases(robot, states, rng, result["notes"])
        if rotations is not None:  # the Panda: pose + posture + 20 capsule pairs, and mink's
            from .bench_collision import collision_cases

            cases += collision_cases(robot, states, rotations, result["notes"])
        result["arms"][name] = {
            "n": robot.n,
            "states": int(states.Q.shape[0]),
            "active_share": states.active_share,
            "cases": {c.name: c.info for c in arm_cases + peers},
        }
        lengths.append(states.Q.shape[0])
    times = interleave(cases, min(lengths), steps, block, rng)
    result["steps"] = {key: stats(t) for key, t in times.items() if not key.endswith(FIRST)}
    for key, s in result["steps"].items():
        first = times[f"{key}/{FIRST}"]
        s["first_call_median_us"] = float(np.median(first) * 1e6)
        pooled = np.concatenate([times[key], first])  # the first calls among the steps
        s["p99_with_first_calls_us"] = float(np.percentile(pooled, 99) * 1e6)
    for key, s in result["steps"].items():
        ref = result["steps"].get(f"{key.split('/', 1)[0]}/dls")
        s["ratio_to_dls"] = s["median_us"] / ref["median_us"] if ref else None
        qp = result["steps"].get(f"{key.split('/', 1)[0]}/qp daqp fast")
        s["ratio_to_qp"] = s["median_us"] / qp["median_us"] if qp else None
    result["procedures"] = {}
    calls = 500 if quick else 5000  # profiled steps per arm
    for name in ARMS:
        robot = BUILTIN[name]()
        result["procedures"][name] = {
            "static": time_static(robot, 5 if quick else 200),
            "motion": time_motion(robot, 1 if quick else 3),
            "batch": time_batch(robot, 3 if quick else 30, rng),
            "profile": profile_hot_step(robot, closed_loop_states(robot, calls, rng), calls),
        }
    result["machine"]["load_average_end"] = (
        list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    )
    result["wall_time_s"] = time.perf_counter() - t_start
    table = tables(result)
    result["table"] = table
    (out / f"{NAME}.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / f"{NAME}.md").write_text(table)
    result["files"] = [str(out / f"{NAME}.json"), str(out / f"{NAME}.md")]
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m experiments.bench_step --out DIR [--quick] [--steps N]``."""
    parser = argparse.ArgumentParser(prog=f"python -m experiments.{NAME}", description=__doc__)
    add_arguments(parser, default_out=f"results/{NAME}")
    args = parser.parse_args(argv)
    res = run(args.out, args.quick, args.steps)
    print(res["table"])
    print(f"{NAME}: {res['wall_time_s']:.1f} s; wrote {', '.join(res['files'])}")
    return 0


def add_arguments(parser: argparse.ArgumentParser, default_out: str) -> None:
    """``--out``, ``--quick``, ``--steps`` (shared with ``qpik bench``)."""
    parser.add_argument("--out", default=default_out, metavar="DIR", help="output folder")
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_STEPS} steps per case (CI)")
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        metavar="N",
        help=f"timed steps per case (default {FULL_STEPS:,}; {QUICK_STEPS} with --quick)",
    )


if __name__ == "__main__":
    sys.exit(main())
