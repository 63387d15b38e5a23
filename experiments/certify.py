r"""Certification campaign: a seeded fuzzer of closed-loop episodes, each step judged independently.

Each **episode** is one closed loop ``q ← q + v dt`` of :class:`qpik.QPController` for
``steps`` steps, drawn from ``np.random.SeedSequence([seed, index])``:

* **arm** — the paper arm (5-joint DH), the 7-DOF example URDF arm, and from the
  ``example-robot-data`` package the Panda URDF (tip ``panda_hand``) and the UR5 URDF with ±2π
  joints (``ur5_robot.urdf``) and with ±π joints (``ur5_joint_limited_robot.urdf``, tip
  ``tool0``); ``a_max``, ``j_max`` of the URDF arms: ``certify_plan.URDF_LIMITS`` (URDF has none);
* **solver** — every installed one (:func:`qpik.available_solvers`), by ``--allot``: ``time``
  (the default) gives each solver a share of the episodes proportional to its steps/s per
  worker in an equal-episodes run (:data:`~experiments.certify_plan.SPEED`), so that every
  solver takes about the same worker time, the fast ones checking more steps (an episode goes
  to the solver furthest behind its share); ``episodes`` gives each the same number (the
  slowest then set the wall time: proxqp and clarabel took 79 % of it). Either way the table
  reports every solver's episodes and steps;
* **arm × form** — each solver's episodes cycle its own seeded order of the 15 pairs (with
  ``allot="episodes"``: arms × solvers × forms in one seeded cycle), so a solver with 15
  episodes or more has run every pair; with ``allot="time"`` that takes about
  ``15 × ΣSPEED / SPEED[s]`` episodes of the campaign for solver ``s`` (790 for proxqp);
* **form** — ``u``: ``step(q, v_prev, u, z)`` with ``u = ẋ_d + K (x_d − x)``, ``z = k ∇w``;
  ``weighted``: the same as tasks (:class:`~qpik.tasks.PositionTask` with the feed-forward and
  :class:`~qpik.tasks.ManipulabilityTask`, one weighted level); ``strict``: three strict levels
  (a :class:`~qpik.tasks.PoseTask` on arms of six joints or more, else a position task; a
  :class:`~qpik.tasks.PostureTask` to the range's middle; the manipulability term); the tasks
  are made once per episode and their target moved by ``set_target``/``set_feedforward``;
* ``dt`` 1, 4 or 10 ms; the jerk bound on or off; damping ``λ`` from ``DAMPINGS``;
* **start** — ``inside`` (at rest, inside the range), ``at_limit`` (at rest, some joints exactly
  at a limit), ``near_limit`` (some joints within 1 mrad of a limit moving toward it at up to
  ``v_max``), ``outside`` (some joints up to 0.2 rad outside, any velocity up to 1.2 ``v_max``),
  ``singular`` (at rest at ``q = 0`` clipped into the range: stretched for these arms);
* **targets** — segments of random length, each a point moving sinusoidally about a centre
  that is reachable (``x(q)`` of a random ``q``) or, one time in five, beyond reach;
* **faults** — one episode in ``FAULT_EVERY`` (:mod:`experiments.certify_plan`; drawn per
  episode with ``allot="time"``, so every solver × arm × form gets some; every
  ``FAULT_EVERY``-th with ``"episodes"``) replaces the solver by one that raises, returns NaN
  or a point outside the box on :data:`FAULT_RATE` of the steps (the general path then runs
  every step).

The loop records each step into arrays made before it (the targets and fault flags are drawn
before it too, in the order a step-by-step loop draws them), and every step is then judged at
once by :func:`experiments.certify_check.judge` (its module doc): violations, mislabelled
statuses, fallbacks. A step that raises is a violation too (``raised``, the error in
``error``), and ends its episode. Episodes are the tasks of :func:`experiments.common.parallel`
(``--backend loky|dask|ray``), checkpointed one by one under ``OUT/checkpoints/certify``.

``python -m experiments.certify --out DIR [--episodes N] [--steps S] [--backend B] [--jobs J]
[--address A] [--allot time|episodes] [--docs docs/guarantees.md]`` writes ``certify.json``,
``certify.md`` and, with ``--docs``, the generated section of that file
(:mod:`experiments.certify_report`). ``--address`` runs the
episodes on a running dask or Ray cluster (its scheduler's address; ``--jobs`` then does not
apply).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from qpik import ControllerConfig, QPController, StepStatus, available_solvers
from qpik.errors import ConfigError
from qpik.tasks import ManipulabilityTask, PoseTask, PositionTask, PostureTask

from .certify_check import CODES, judge
from .certify_plan import ALLOTS, SPEED, Target, arm, joint_range, plan, start_state
from .certify_report import COUNTS, docs_section, table, totals, write_docs
from .checkpoint import RunInterrupted, TaskStore, task_key
from .cluster import ADDRESS_VARIABLES
from .common import BACKENDS, checkpoint_dir, parallel, progress, write_json

GAIN = 10.0  # [1/s] task feedback K
NULLSPACE_GAIN = 0.5  # [rad/s per m³/rad]
FAULT_RATE = 0.05  # share of a faulty episode's steps whose solve fails
EPISODES, STEPS, SEED = 240, 1000, 22
QUICK_EPISODES, QUICK_STEPS = 10, 40


class FaultySolver:
    """A solver that fails on the steps it is armed for: raises, returns NaN or a point 1 rad/s
    outside the box (``kind`` cycles); ``fired`` says whether the last armed step failed."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.name = inner, f"{inner.name} (fault injected)"
        self.armed, self.fired, self.count = False, False, 0

    def reset(self) -> None:
        self.inner.reset()

    def solve(self, qp: Any) -> Any:
        if not self.armed:
            return self.inner.solve(qp)
        self.armed, self.fired = False, True
        self.count += 1
        if self.count % 3 == 0:
            raise RuntimeError("injected fault")
        out = self.inner.solve(qp)
        x = np.full(qp.n, np.nan) if self.count % 3 == 1 else np.asarray(qp.ub, float) + 1.0
        return dataclasses.replace(out, x=x, found=True)


def episode(spec: dict[str, Any]) -> dict[str, Any]:
    """Run and judge one episode (module doc); its spec and its counts.

    The loop records each step's inputs and outcome into arrays made before it (and, for the
    weighted forms, the kinematics the checker's closed form needs); the checker judges them
    all at once after the loop."""
    t0 = time.perf_counter()
    robot = arm(spec["arm"])
    lim, n, dt, steps, form = robot.limits, robot.n, spec["dt"], spec["steps"], spec["form"]
    rng = np.random.default_rng(spec["seed"])
    use_jerk = spec["jerk"] and lim.j_max is not None
    cfg = ControllerConfig(
        solver=spec["solver"],
        priority="strict" if form == "strict" else "weighted",
        dt=dt,
        use_jerk=use_jerk,
        damping=spec["damping"],
        nullspace_gain=NULLSPACE_GAIN,
    )
    ctrl = QPController(robot, cfg)
    faulty = FaultySolver(ctrl.solver) if spec["fault"] else None
    if faulty is not None:
        ctrl.solver = faulty
    q, v_prev = start_state(robot, spec["start"], rng)
    a_prev = np.zeros(n)
    viable = spec["start"] in ("inside", "at_limit", "singular")
    lo, hi = joint_range(robot)
    target = Target(robot, spec["arm"], steps, dt, rng, FAULT_RATE if faulty else None)
    weighted = form != "strict"
    rec: dict[str, Any] = {k: np.zeros((steps, n)) for k in ("q", "v_prev", "a_prev", "v")}
    rec.update(status=np.zeros(steps, np.int8), relaxed=np.zeros((steps, n), bool))
    rec.update(message=np.zeros(steps, bool), fault=np.zeros(steps, bool))
    if weighted:
        rec.update(J=np.zeros((steps, 3, n)), u=np.zeros((steps, 3)), z=np.zeros((steps, n)))
    Q, VP, AP, V, ST, REL, MSG, FLT = (rec[k] for k in
        ("q", "v_prev", "a_prev", "v", "status", "relaxed", "message", "fault"))  # fmt: skip
    XD, XD_DOT = target.xd, target.xd_dot
    if weighted:
        JJ, UU, ZZ = rec["J"], rec["u"], rec["z"]
        kinematics = robot.kinematics
    if form != "u":  # made once, the first task's target moved by its setters
        tasks, first = _tasks(form, XD[0], XD_DOT[0], target.rot[0], 0.5 * (lo + hi), n)
        goals, feedforward = _first_targets(first, target)
    codes = {s: CODES[s.value] for s in StepStatus}
    step, jerk_arg, error = ctrl.step, None, ""
    for k in range(steps):
        Q[k], VP[k], AP[k] = q, v_prev, a_prev
        if faulty is not None:
            faulty.armed, faulty.fired = bool(target.armed[k]), False
        if use_jerk:
            jerk_arg = a_prev
        if weighted:
            x, jac, _w, grad = kinematics(q)
            JJ[k], z = jac, ZZ[k]
            UU[k] = u = XD_DOT[k] + GAIN * (XD[k] - x)
            np.multiply(NULLSPACE_GAIN, grad, out=z)
        try:
            if form == "u":
                res = step(q, v_prev, u, z, a_prev=jerk_arg)
            else:
                first.set_target(goals[k])
                first.set_feedforward(feedforward[k])
                res = step(q, v_prev, tasks=tasks, a_prev=jerk_arg)
        except Exception as exc:  # never for valid input: a violation, the episode ends here
            error = f"step {k}: {type(exc).__name__}: {exc}"
            rec = {key: value[:k] for key, value in rec.items()}
            break
        v = res.v
        V[k], ST[k], MSG[k] = v, codes[res.status], bool(res.message)
        if use_jerk:  # the checker reads it only with the jerk bound on
            REL[k] = res.box.jerk_relaxed
        if faulty is not None:
            FLT[k], faulty.armed = faulty.fired, False
        a_prev = (v - v_prev) / dt
        q, v_prev = q + v * dt, v
    limits = {k: getattr(lim, k) for k in ("q_min", "q_max", "v_max", "a_max", "j_max")}
    check = {"dt": dt, "jerk": use_jerk, "weighted": weighted, "viable": viable}
    counts = judge(rec, limits, {**check, "damping": spec["damping"]})
    if error:  # the step that raised is a checked step with a violation
        counts["steps"] += 1
        counts["violations"] += 1
    counts["raised"] = int(bool(error))
    return {**spec, **counts, "error": error, "jerk": use_jerk,
            "wall_s": time.perf_counter() - t0}  # fmt: skip


def _first_targets(first: Any, target: Target) -> tuple[np.ndarray, np.ndarray]:
    """The first strict task's target and feed-forward at each step: the position and
    velocity of the target, or, for a pose task, the 4x4 pose and ``[ẋ_d, 0, 0, 0]``."""
    if not isinstance(first, PoseTask):
        return target.xd, target.xd_dot
    steps = target.xd.shape[0]
    goals = np.zeros((steps, 4, 4))
    goals[:, :3, :3], goals[:, :3, 3], goals[:, 3, 3] = target.rot, target.xd, 1.0
    return goals, np.concatenate([target.xd_dot, np.zeros((steps, 3))], axis=1)


def _tasks(
    form: str, xd: np.ndarray, xd_dot: np.ndarray, rot: np.ndarray, middle: np.ndarray, n: int
) -> tuple[list[Any], Any]:
    """The tasks of a ``weighted`` step (one level) or a ``strict`` one (three levels; a pose
    task first on arms of six joints or more), module doc, and the first task (the one whose
    target moves: made once per episode, moved by its setters)."""
    position = PositionTask(xd, gain=GAIN, feedforward=xd_dot)
    if form == "weighted":
        return [position, ManipulabilityTask(NULLSPACE_GAIN)], position
    first: Any = position
    if n >= 6:
        first = PoseTask(_pose(rot, xd), gain=GAIN, feedforward=np.r_[xd_dot, 0.0, 0.0, 0.0])
    levels = [[first], [PostureTask(middle, gain=1.0)], [ManipulabilityTask(NULLSPACE_GAIN)]]
    return levels, first


def _pose(rot: np.ndarray, x: np.ndarray) -> np.ndarray:
    goal = np.eye(4)
    goal[:3, :3], goal[:3, 3] = rot, x
    return goal


def run(
    out_dir: str | Path,
    quick: bool = False,
    *,
    jobs: int = 1,
    backend: str = "loky",
    episodes: int | None = None,
    steps: int | None = None,
    seed: int = SEED,
    solvers: tuple[str, ...] | None = None,
    allot: str = "time",
    **_: Any,
) -> dict[str, Any]:
    """The campaign (module doc); returns its totals, tables and speed. ``solvers`` [every
    installed one] restricts the solvers; ``allot`` (:data:`ALLOTS`) shares the episodes out."""
    out = Path(out_dir)
    episodes = (QUICK_EPISODES if quick else EPISODES) if episodes is None else episodes
    steps = (QUICK_STEPS if quick else STEPS) if steps is None else steps
    installed = tuple(available_solvers())
    solvers = installed if solvers is None else tuple(solvers)
    unknown = [s for s in solvers if s not in installed]
    if unknown or not solvers or episodes < 1 or steps < 1:
        raise ConfigError(
            f"solvers={list(solvers)!r} must be installed ones {list(installed)}, "
            f"episodes={episodes} and steps={steps} at least 1"
        )
    specs = plan(episodes, steps, seed, solvers, allot)
    tasks = [(episode, (s,)) for s in specs]
    store = TaskStore(checkpoint_dir(out, "certify"))
    loaded = sum(store.path(task_key(f, a)).exists() for f, a in tasks)  # resumed, not rerun
    t0 = time.perf_counter()
    rows = parallel(tasks, jobs, backend, checkpoint=store.dir)
    wall = time.perf_counter() - t0
    per_solver, per_form, per_arm = (totals(rows, k) for k in ("solver", "form", "arm"))
    total = sum(r["steps"] for r in rows)
    markdown = "\n\n".join(
        [table(per_solver, "solver"), table(per_form, "form"), table(per_arm, "arm")]
    )
    out.mkdir(parents=True, exist_ok=True)
    (out / "certify.md").write_text(markdown + "\n")
    write_json(out / "certify_episodes.json", rows)
    grand = {k: sum(r[k] for r in rows) for k in COUNTS}
    return {
        "episodes": episodes,
        "steps_per_episode": steps,
        "seed": seed,
        "backend": backend,
        "jobs": jobs,
        "solvers": list(solvers),
        "allot": allot,
        "speed": {s: SPEED.get(s, min(SPEED.values())) for s in solvers},
        "wall_time_s": wall,
        "loaded_from_checkpoint": loaded,
        "worker_time_s": sum(r["wall_s"] for r in rows),
        "steps_per_s": total / wall if wall > 0 else None,
        "totals": grand,
        "per_solver": per_solver,
        "per_form": per_form,
        "per_arm": per_arm,
        "markdown": markdown,
        "summary": [
            f"{episodes} episodes, {total} steps checked in {wall:.0f} s ({total / wall:.0f} "
            f"steps/s): {grand['violations']} violations ({grand['raised']} steps raised), "
            f"{grand['mislabelled']} mislabelled "
            f"statuses, {grand['fallback_natural']} fallbacks without an injected fault",
        ],
    }


def main(argv: list[str] | None = None) -> int:
    """Command line (module doc)."""
    parser = argparse.ArgumentParser(prog="python -m experiments.certify", description=__doc__)
    parser.add_argument(
        "--out", default="results/certify", help="output folder (default %(default)s)"
    )
    parser.add_argument(
        "--quick", action="store_true", help=f"{QUICK_EPISODES} episodes of {QUICK_STEPS} steps"
    )
    parser.add_argument("--episodes", type=int, default=None, help=f"episodes (default {EPISODES})")
    parser.add_argument(
        "--steps", type=int, default=None, help=f"steps per episode (default {STEPS})"
    )
    parser.add_argument(
        "--seed", type=int, default=SEED, help="campaign seed (default %(default)s)"
    )
    parser.add_argument("--jobs", type=int, default=1, help="workers (-1: every core; default 1)")
    parser.add_argument("--backend", default="loky", choices=BACKENDS, help="default %(default)s")
    parser.add_argument(
        "--solvers", default=None, help="comma-separated (default: every installed)"
    )
    parser.add_argument(
        "--allot",
        default="time",
        choices=ALLOTS,
        help="episodes per solver: for equal worker time (SPEED) or equal (default %(default)s)",
    )
    parser.add_argument(
        "--address",
        default=None,
        help="a running cluster's scheduler for --backend dask (tcp://HOST:8786) or ray "
        "(HOST:6379); default $DASK_SCHEDULER_ADDRESS or $RAY_ADDRESS, else a local cluster",
    )
    parser.add_argument("--docs", type=Path, default=None, help="write the generated section here")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    args = parser.parse_args(argv)  # fmt: skip
    if args.address is not None:
        if args.backend not in ADDRESS_VARIABLES:
            parser.error(f"--address needs --backend dask or ray, not {args.backend!r}")
        os.environ[ADDRESS_VARIABLES[args.backend]] = args.address  # read by experiments.cluster
    with progress("certify", args.quiet) as lines:
        lines.start("certify")
        try:
            res = run(args.out, args.quick, jobs=args.jobs, backend=args.backend,
                      episodes=args.episodes, steps=args.steps, seed=args.seed,
                      solvers=args.solvers and tuple(args.solvers.split(",")),
                      allot=args.allot)  # fmt: skip
        except (RunInterrupted, ConfigError) as exc:
            lines.end("certify", "failed")
            print(f"certify: {exc}", file=sys.stderr)
            return 2 if isinstance(exc, ConfigError) else 1
        lines.end("certify")
    write_json(Path(args.out) / "certify.json", res)
    print(res["summary"][0])
    print(res["markdown"])
    if args.docs is not None:
        words = ["python -m experiments.certify", *map(shlex.quote, argv or sys.argv[1:])]
        write_docs(args.docs, docs_section(res, " ".join(words)))
    bad = res["totals"]["violations"] + res["totals"]["mislabelled"]
    return 1 if bad else 0


if __name__ == "__main__":  # the imported module's main: its tasks pickle by reference
    from experiments.certify import main as _main

    sys.exit(_main())
