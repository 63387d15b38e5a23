"""The straight-line cold start against toppra: planned durations, and the executed move.

For each home pose the joint path ``q(s)`` of the line ``x(q_home) → x_start`` is the one the
cold start plans (:func:`qpik.motion.line.line_joint_path`: limit-aware IK continuation at 129
points, cubic spline). On that same path, under the same joint limits:

* ``time_optimal`` — :func:`qpik.motion.timing.time_optimal` (full velocity and acceleration
  limits; ``_jerk``: also the jerk limit, switching points smoothed), planned duration;
* ``toppra`` — ``toppra.algorithm.TOPPRA`` with ``JointVelocityConstraint`` and
  ``JointAccelerationConstraint`` on the same grid (1000 intervals), rest to rest: the
  independent reference;
* ``sync`` — the *executed* move: :class:`qpik.motion.ColdStart` (its default planner and
  limits, ``dt`` = 1 ms, the QP with task scaling) driven from rest by a hand-written loop
  ``q ← q + v dt`` with the model's ``x(q)`` as the measurement, no noise; the synchronisation
  time is the first time after which ``‖x_start − x(q)‖ < 0.1 mm`` holds (checked over
  :data:`HOLD` s of tracking after the handover). Also measured on that run: the largest
  distance of ``x(q)`` from the segment up to the handover (line deviation), the samples over
  the position, velocity, acceleration and jerk limits (finite differences of the commands from
  rest, this script's own check: tolerance 1e-9 of the limit), the velocity change across the
  handover over ``a_max dt``, and the median wall time of one ``step`` during the move. Run
  twice: with the controller's default box (``executed``: both arms declare ``j_max``, so the
  box bounds the jerk too and every counted limit is the box's) and with ``use_jerk = false``
  (``executed_jerk_off``: the jerk count is the plan's and the feedback's, not a bound of the
  box). The plan is jerk-limited in both (the planner smooths whenever ``j_max`` is declared):
  its cost is ``ratio_jerk`` (the jerk-limited plan over toppra's, which bounds velocity and
  acceleration only), stated in the summary.

Cases: the paper arm's default move (``q_home`` = 0.5 rad on every joint to (70, 30, 60) mm)
and 20 homes uniform in ``[−π/2, π/2]⁵`` (seed :data:`SEED`); the Panda from its "ready" pose
and 20 homes uniform in its joint range shrunk by 0.2 rad, to (0.45, 0.10, 0.45) m. Homes whose
line is infeasible within the position limits (the cold start then moves in joint space) are
counted and left out of the ratios; their executed moves (the joint-space fallback) are
reported apart, as are the steps whose QP fell back (``solver_fallback_steps``). Reported:
the ratios to toppra (median and max), the
largest planned joint velocity, acceleration and jerk over the limits on 20 001 samples of
each plan (chain rule through ``q(s)``, jerk by finite differences of ``q̈``), the median (and
smallest) wall time of one plan, and the executed figures above.

``python -m experiments.timing_vs_toppra --out DIR [--quick] [--jobs N] [--backend B]`` (quick:
the default move and one random home per arm, planned; the executed move on the paper arm's
default move only). One task per home, checkpointed (a rerun with the same ``--out`` resumes).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from qpik.config import ControllerConfig
from qpik.controller import QPController, StepStatus
from qpik.motion import ColdStart, MotionPhase
from qpik.motion.line import line_joint_path
from qpik.motion.timing import PathTiming, time_optimal
from qpik.robots import DHChain, panda, paper_arm
from qpik.trajectory import segment_distance

from .common import checkpoint_dir, exit_main, markdown_table, parallel, save_figure
from .panda_limits import MC_MARGIN, READY, WORKSPACE_TRAJECTORY

SEED = 12
N_HOMES, N_HOMES_QUICK = 20, 1
DT = 1e-3  # control period of the executed move [s]
HOLD = 0.1  # tracking after the handover over which the synchronisation is checked [s]
SYNC_TOLERANCE = 1e-4  # [m], the paper's ε
LIMIT_RTOL = 1e-9  # a sample over its limit by more than this share of it counts [1]
SCALE_WEIGHT = 0.01  # μ of the QP's task scaling during the move (the cold start's default)
#: null-space gain k of the move [rad/s per m³/rad]: w is ~3e-4 m³ on the paper arm, ~0.05 m³
#: on the Panda, so the same joint-speed share of ∇w needs a ~100x smaller gain there
NULLSPACE_GAIN = {"paper_arm": 300.0, "panda": 1.0}
#: the executed runs: result key -> ``ControllerConfig.use_jerk`` (None: the default)
RUNS = {"executed": None, "executed_jerk_off": False}
GRID = 1000  # grid intervals of time_optimal and toppra
REPEATS = 5  # plans per case for the median wall time
DENSE = 20001  # samples of the independent limit check
PAPER_START = (0.070, 0.030, 0.060)  # [m], the default trajectory's start


def toppra_timing(
    spline: CubicSpline, robot: DHChain
) -> tuple[float, np.ndarray, np.ndarray, float, list]:
    """toppra's ``(duration [s], grid s [m], ṡ on it [m/s], wall time [s], dense peaks)``: the
    peaks are the largest ``|q̇|/v`` and ``|q̈|/a`` of its trajectory on :data:`DENSE` samples."""
    import toppra
    import toppra.algorithm
    import toppra.constraint

    toppra.setup_logging("ERROR")
    lim = robot.limits
    path = toppra.SplineInterpolator(spline.x, spline(spline.x))
    constraints = [
        toppra.constraint.JointVelocityConstraint(lim.v_max),
        toppra.constraint.JointAccelerationConstraint(lim.a_max),
    ]
    grid = np.linspace(spline.x[0], spline.x[-1], GRID + 1)
    t0 = time.perf_counter()
    algo = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid)
    traj = algo.compute_trajectory(0.0, 0.0)
    wall = time.perf_counter() - t0
    if traj is None:
        return float("nan"), grid, np.full_like(grid, np.nan), wall, [float("nan")] * 2
    t = np.linspace(0.0, traj.duration, DENSE)
    peaks = [
        float(np.max(np.abs(traj(t, k)) / lim_k)) for k, lim_k in ((1, lim.v_max), (2, lim.a_max))
    ]
    return float(traj.duration), grid, np.asarray(algo.problem_data.sd_vec), wall, peaks


def dense_peaks(plan: PathTiming, spline: CubicSpline, robot: DHChain) -> list[float]:
    """Largest ``|q̇|/v``, ``|q̈|/a`` (chain rule) and ``|Δq̈/Δt|/j`` of the plan on
    :data:`DENSE` samples: an independent check of the limits, not the planner's own."""
    lim = robot.limits
    t = np.linspace(0.0, plan.duration, DENSE)
    s, sd, sdd = plan.sample(t)
    d1 = spline(s, 1)
    qdd = d1 * sdd[:, None] + spline(s, 2) * (sd**2)[:, None]
    jerk = np.abs(np.diff(qdd, axis=0)) / (t[1] - t[0])
    return [
        float(np.max(np.abs(d1 * sd[:, None]) / lim.v_max)),
        float(np.max(np.abs(qdd) / lim.a_max)),
        float(np.max(jerk / lim.j_max)) if lim.j_max is not None else float("nan"),
    ]


def _ours(spline: CubicSpline, robot: DHChain, jerk: bool) -> tuple[PathTiming, float, float]:
    """The plan, the median and the smallest wall time of :data:`REPEATS` plans [s]."""
    lim = robot.limits
    j_max = lim.j_max if jerk else None
    walls = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        plan = time_optimal(spline, spline.x[-1], lim.v_max, lim.a_max, j_max=j_max, grid=GRID)
        walls.append(time.perf_counter() - t0)
    return plan, float(np.median(walls)), float(np.min(walls))


def limit_violations(q: np.ndarray, v: np.ndarray, lim: Any, dt: float) -> dict[str, int]:
    """Samples over each joint limit of an executed motion: positions ``q`` (N+1, n) [rad],
    commands ``v`` (N, n) [rad/s] from rest; acceleration and jerk by backward differences."""
    a = np.diff(np.vstack([np.zeros((1, v.shape[1])), v]), axis=0) / dt
    j = np.diff(np.vstack([np.zeros((1, v.shape[1])), a]), axis=0) / dt
    over = 1.0 + LIMIT_RTOL
    counts = {
        "position": int(np.sum((q < lim.q_min - 1e-9) | (q > lim.q_max + 1e-9))),
        "velocity": int(np.sum(np.abs(v) > lim.v_max * over)),
        "acceleration": int(np.sum(np.abs(a) > lim.a_max * over)),
    }
    if lim.j_max is not None:
        counts["jerk"] = int(np.sum(np.abs(j) > lim.j_max * over))
    return counts


def executed(
    robot: DHChain, q_home: np.ndarray, x_start: np.ndarray, *, use_jerk: bool | None = None
) -> dict[str, Any]:
    """The executed move of :class:`~qpik.motion.ColdStart` from rest (module doc)."""
    cfg = ControllerConfig(dt=DT, scale_weight=SCALE_WEIGHT, use_jerk=use_jerk)
    ctrl = QPController(robot, cfg)
    motion = ColdStart(ctrl, x_start, nullspace_gain=NULLSPACE_GAIN[robot.name], q=q_home)
    q, v, a = q_home.copy(), np.zeros(robot.n), np.zeros(robot.n)
    qs, vs, walls, handover, solver_fallbacks = [q.copy()], [], [], None, 0
    while handover is None or len(vs) < handover + round(HOLD / DT):
        out = motion.step(q, v, a_prev=a)
        solver_fallbacks += out.step is not None and out.step.status is StepStatus.FALLBACK
        if handover is None and out.phase is not MotionPhase.COLD_START:
            handover = len(vs)
        if handover is None:
            walls.append(out.solve_time)
        a, v = (out.v - v) / DT, out.v
        q = q + v * DT
        qs.append(q.copy())
        vs.append(v.copy())
    q_arr, v_arr = np.array(qs), np.array(vs)
    x = np.array([robot.position(qk) for qk in q_arr])
    far = np.flatnonzero(np.linalg.norm(x - x_start, axis=1) >= SYNC_TOLERANCE)
    sync = (int(far[-1]) + 1) * DT if far.size else 0.0
    jump = np.abs(v_arr[handover] - v_arr[handover - 1]) / (robot.limits.a_max * DT)
    return {
        "status": motion.status.value,
        "planned_s": motion.duration,
        "handover_s": handover * DT,
        "sync_s": sync if far.size == 0 or far[-1] + 1 < x.shape[0] else float("nan"),
        "line_deviation_m": float(segment_distance(x[: handover + 1], x[0], x_start).max()),
        "violations": limit_violations(q_arr, v_arr, robot.limits, DT),
        "handover_dv_ratio": float(np.max(jump)),
        "step_median_s": float(np.median(walls)),
        "fallback": motion.info().get("fallback", ""),
        "solver_fallback_steps": int(solver_fallbacks),
    }


def one_case(
    robot: DHChain, q_home: np.ndarray, x_start: np.ndarray, *, execute: bool = True
) -> dict[str, Any]:
    """Durations and wall times of one home, and its executed move if ``execute``."""
    line = line_joint_path(robot, q_home, x_start)
    row: dict[str, Any] = {
        "q_home": q_home.tolist(),
        "length_m": line.length,
        "feasible": line.feasible,
    }
    if not line.feasible:  # the cold start's joint-space fallback: executed, reported apart
        if execute:
            for key, use_jerk in RUNS.items():
                row[key] = executed(robot, q_home, x_start, use_jerk=use_jerk)
        return row
    spline = line.spline()
    plain, wall, wall_min = _ours(spline, robot, jerk=False)
    smooth, wall_jerk, wall_jerk_min = _ours(spline, robot, jerk=True)
    reference, grid, sd_ref, wall_ref, peaks_ref = toppra_timing(spline, robot)
    row.update(
        time_optimal_s=plain.duration,
        time_optimal_jerk_s=smooth.duration,
        toppra_s=reference,
        ratio=plain.duration / reference,
        ratio_jerk=smooth.duration / reference,
        smoothing_s=smooth.smoothing,
        dense_peaks=dense_peaks(plain, spline, robot)[:2],
        dense_peaks_toppra=peaks_ref,
        dense_peaks_jerk=dense_peaks(smooth, spline, robot),
        wall_s=wall,
        wall_jerk_s=wall_jerk,
        wall_min_s=wall_min,
        wall_jerk_min_s=wall_jerk_min,
        wall_toppra_s=wall_ref,
    )
    if execute:
        for key, use_jerk in RUNS.items():
            row[key] = run = executed(robot, q_home, x_start, use_jerk=use_jerk)
            row[f"ratio_sync{key.removeprefix('executed')}"] = run["sync_s"] / reference
    row["_curves"] = (spline, plain, smooth, grid, sd_ref)
    return row


def homes(robot: DHChain, count: int, rng: np.random.Generator) -> list[np.ndarray]:
    lim = robot.limits
    if robot.name == "paper_arm":
        return [np.full(5, 0.5), *rng.uniform(-np.pi / 2, np.pi / 2, (count, 5))]
    lo, hi = lim.q_min + MC_MARGIN, lim.q_max - MC_MARGIN
    return [np.array(READY), *rng.uniform(lo, hi, (count, robot.n))]


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Median and max of each ratio over the feasible rows, the median wall times [s], and the
    executed figures of the rows that ran (worst line deviation, handover jump, violations)."""
    ok = [r for r in rows if r["feasible"] and np.isfinite(r["toppra_s"])]
    out: dict[str, Any] = {"cases": len(rows), "feasible": len(ok)}
    for key in ("ratio", "ratio_jerk"):
        vals = np.array([r[key] for r in ok])
        out[key] = {"median": float(np.median(vals)), "max": float(np.max(vals))}
    for key in ("wall_s", "wall_jerk_s", "wall_min_s", "wall_jerk_min_s", "wall_toppra_s"):
        out[key] = float(np.median([r[key] for r in ok]))
    out["dense_peaks"] = np.max([r["dense_peaks"] for r in ok], axis=0).tolist()
    for key in ("dense_peaks_jerk", "dense_peaks_toppra"):
        out[key] = np.max([r[key] for r in ok], axis=0).tolist()
    for key in RUNS:
        ran = [r for r in ok if key in r]
        if ran:
            sync = np.array([r[f"ratio_sync{key.removeprefix('executed')}"] for r in ran])
            out[key] = _executed_summary([r[key] for r in ran])
            out[key]["ratio_sync"] = {
                "median": float(np.nanmedian(sync)),
                "max": float(np.nanmax(sync)),
            }
        apart = [r[key] for r in rows if not r["feasible"] and key in r]
        if apart:  # the joint-space fallback's moves: no toppra reference (no line path)
            out[f"{key}_fallback"] = _executed_summary(apart)
    return out


def _executed_summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Cases, converged, synchronised (to 0.1 mm by the end), worst line deviation and handover
    jump, summed violations and solver fallback steps, median step time of executed moves."""
    return {
        "cases": len(runs),
        "converged": sum(x["status"] == "converged" for x in runs),
        "synchronised": sum(bool(np.isfinite(x["sync_s"])) for x in runs),
        "line_deviation_max_m": max(x["line_deviation_m"] for x in runs),
        "handover_dv_ratio_max": max(x["handover_dv_ratio"] for x in runs),
        "violations": {k: sum(x["violations"][k] for x in runs) for k in runs[0]["violations"]},
        "solver_fallback_steps": sum(x["solver_fallback_steps"] for x in runs),
        "step_median_s": float(np.median([x["step_median_s"] for x in runs])),
    }


def _figure(row: dict[str, Any], rows: dict[str, list[dict[str, Any]]], out: Path) -> str:
    """Phase plane of the default move and the ratios of every case."""
    import matplotlib.pyplot as plt

    _, plain, smooth, grid, sd_ref = row["_curves"]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    mm = 1e3
    ax.plot(plain.s_grid * mm, plain.sdot_limit * mm, "k:", label="velocity limit curve")
    ax.plot(grid * mm, sd_ref * mm, lw=3, alpha=0.4, label=f"toppra {row['toppra_s']:.3f} s")
    ax.plot(plain.s_grid * mm, plain.sdot_grid * mm, label=f"time_optimal {plain.duration:.3f} s")
    t = np.linspace(0.0, smooth.duration, 2001)
    s, sd, _ = smooth.sample(t)
    ax.plot(s * mm, sd * mm, "--", label=f"time_optimal + jerk {smooth.duration:.3f} s")
    top = 1.3 * float(np.nanmax(sd_ref)) * mm
    ax.set(xlabel="s [mm]", ylabel="ṡ [mm/s]", ylim=(0, top), title="paper arm, default move")
    ax.legend(fontsize=7)
    keys = ("ratio", "ratio_jerk", "ratio_sync")
    for k, (name, group) in enumerate(rows.items()):
        ok = [r for r in group if r["feasible"]]
        for j, key in enumerate(keys):
            vals = [r[key] for r in ok if key in r]
            x = 3 * k + j + np.zeros(len(vals))
            bx.plot(x, vals, "o", ms=3, color=f"C{j}", label=None if k else key)
        bx.text(3 * k + 1, 0.05, name, ha="center")
    bx.axhline(1.0, color="k", lw=0.5)
    bx.axhline(1.1, color="k", lw=0.5, ls="--")
    bx.set(ylabel="duration / toppra (sync: executed)", xticks=[], ylim=(0, None))
    bx.legend(fontsize=7)
    return save_figure(fig, out, "timing_vs_toppra")


def _ratio(r: dict[str, float], digits: int = 3) -> str:
    return f"{r['median']:.{digits}f} / {r['max']:.{digits}f}"


def table_markdown(summary: dict[str, dict[str, Any]]) -> str:
    """Two tables, one line per arm: the planned durations (ratios to toppra, median / max;
    peaks; wall time per plan), and the executed moves."""
    body = []
    for name, s in summary.items():
        body.append(
            [
                name,
                f"{s['feasible']} / {s['cases']}",
                _ratio(s["ratio"]),
                _ratio(s["ratio_jerk"]),
                " / ".join(f"{x:.4f}" for x in s["dense_peaks"]),
                " / ".join(f"{x:.4f}" for x in s["dense_peaks_jerk"]),
                " / ".join(f"{x:.4f}" for x in s["dense_peaks_toppra"]),
                f"{s['wall_s'] * 1e3:.2f} ({s['wall_min_s'] * 1e3:.2f})",
                f"{s['wall_jerk_s'] * 1e3:.2f} ({s['wall_jerk_min_s'] * 1e3:.2f})",
                f"{s['wall_toppra_s'] * 1e3:.2f}",
            ]
        )
    header = [
        "arm",
        "feasible lines (the rest: joint-space fallback)",
        "time_optimal / toppra (median / max)",
        "with jerk / toppra",
        "peak v / a (dense)",
        "with jerk: peak v / a / j (dense)",
        "toppra: peak v / a (dense)",
        "wall per plan [ms]: median (min)",
        "with jerk [ms]",
        "toppra wall [ms]",
    ]
    planned = markdown_table(header, body)
    body = []
    for (name, s), key in ((item, key) for item in summary.items() for key in RUNS):
        for part, what in ((key, "line moves"), (f"{key}_fallback", "joint-space fallback")):
            e = s.get(part)
            if e is None:
                continue
            body.append(
                [
                    f"{name}, use_jerk {'default (on)' if RUNS[key] is None else 'off'}, {what}",
                    f"{e['converged']} / {e['cases']}"
                    if "ratio_sync" in e  # a fallback's status is line_infeasible
                    else f"{e['synchronised']} / {e['cases']} synchronised",
                    _ratio(e["ratio_sync"]) if "ratio_sync" in e else "- (no line path)",
                    f"{e['line_deviation_max_m'] * 1e3:.5f}",
                    " / ".join(str(v) for v in e["violations"].values()),
                    f"{e['handover_dv_ratio_max']:.3f}",
                    str(e["solver_fallback_steps"]),
                    f"{e['step_median_s'] * 1e6:.0f}",
                ]
            )
    header = [
        "arm, box (executed), moves",
        "converged",
        "sync time / toppra (median / max)",
        "max line deviation [mm]",
        "samples over q / v / a / j",
        "max handover |Δv| / (a_max dt)",
        "solver fallback steps",
        "step [µs] (median)",
    ]
    return planned + "\n\n" + markdown_table(header, body)


#: the arms: name -> (robot factory, line end x_start [m])
ARMS = {"paper_arm": (paper_arm, PAPER_START), "panda": (panda, WORKSPACE_TRAJECTORY["start"])}


def arm_case(arm: str, q_home: list[float], execute: bool) -> dict[str, Any]:
    """:func:`one_case` of arm ``arm`` (a key of :data:`ARMS`): one task of :func:`run`."""
    make, x_start = ARMS[arm]
    return one_case(make(), np.array(q_home), np.array(x_start), execute=execute)


def run(
    out_dir: str | Path, quick: bool = False, *, jobs: int = 1, backend: str = "loky", **_: Any
) -> dict[str, Any]:
    """Every case of both arms (module doc); one task per home, checkpointed under
    ``out_dir/checkpoints/timing_vs_toppra`` (:func:`experiments.common.parallel`)."""
    out = Path(out_dir)
    count = N_HOMES_QUICK if quick else N_HOMES
    tasks, names = [], []
    for name, (make, _x) in ARMS.items():
        rng = np.random.default_rng(SEED)
        for k, q in enumerate(homes(make(), count, rng)):
            execute = not quick or (name == "paper_arm" and k == 0)
            tasks.append((arm_case, (name, q.tolist(), execute)))
            names.append(name)
    done = parallel(tasks, jobs, backend, checkpoint=checkpoint_dir(out, "timing_vs_toppra"))
    rows: dict[str, list[dict[str, Any]]] = {name: [] for name in ARMS}
    for name, row in zip(names, done, strict=True):
        rows[name].append(row)
    summary = {name: summarise(group) for name, group in rows.items()}
    figure = _figure(rows["paper_arm"][0], rows, out)
    default = {k: v for k, v in rows["paper_arm"][0].items() if k != "_curves"}
    for group in rows.values():
        for r in group:
            r.pop("_curves", None)
    markdown = table_markdown(summary)
    (out / "timing_vs_toppra.md").write_text(markdown + "\n")
    run_ = default["executed"]
    lines = [
        f"default move: time_optimal {default['time_optimal_s']:.4f} s (jerk "
        f"{default['time_optimal_jerk_s']:.4f} s), toppra {default['toppra_s']:.4f} s; executed "
        f"(ColdStart): sync {run_['sync_s']:.3f} s = {default['ratio_sync']:.3f} x toppra, "
        f"line deviation {run_['line_deviation_m'] * 1e3:.5f} mm, handover |Δv| "
        f"{run_['handover_dv_ratio']:.3f} a_max dt",
        *(
            f"{name}: the jerk bound costs {s['ratio_jerk']['median'] - 1:+.2%} (median) / "
            f"{s['ratio_jerk']['max'] - 1:+.2%} (max) of the planned time over toppra "
            f"(velocity and acceleration only)"
            for name, s in summary.items()
        ),
        *markdown.splitlines(),
    ]
    return {
        "default_move": default,
        "summary": lines,
        "per_arm": summary,
        "cases": rows,
        "markdown": markdown,
        "figures": [figure],
    }


if __name__ == "__main__":
    exit_main(run, "timing_vs_toppra")
