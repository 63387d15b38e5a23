"""The cold start's line on a joint path chosen through the null space, against toppra.

TOPP-RA times a *given* joint path; a redundant arm holds the line along infinitely many.
:func:`qpik.motion.fastest.fastest_line` searches them for a shorter time-optimal duration
(its module doc). For each home of :mod:`experiments.timing_vs_toppra` (the paper arm's default
move and 20 random homes, the Panda's ready pose and 20 random homes, same seed), on the same
limits:

* ``toppra_s`` — toppra on the continuation's path (the IK continuation of
  :func:`qpik.motion.line.line_joint_path`): the reference every ratio divides by;
* ``default_s`` — the default planner's duration on that path (jerk-limited);
* ``fastest_s`` — :func:`~qpik.motion.fastest.fastest_line`'s duration (jerk-limited, on its
  path); ``ratio`` = ``fastest_s / toppra_s``, the figure the target is stated in;
* ``toppra_fastest_s`` — toppra on the fastest path (velocity and acceleration only): an
  independent check that the path itself is faster (``ratio_toppra``);
* ``dense_peaks`` — the fastest plan's largest ``|q̇|/v``, ``|q̈|/a``, ``|q⃛|/j`` on 20 001
  samples (:func:`experiments.timing_vs_toppra.dense_peaks`), and ``line_deviation_m``, the
  largest distance of the planned points from the line (forward kinematics);
* ``bound_s`` (paper arm) — a lower bound on the duration of *any* joint path of the line:
  the paper arm's first joint turns about the vertical and the four others are parallel, so the
  end effector's azimuth is ``q_1`` (or ``q_1 + π``, on the branch of the home) whatever the
  other joints do; the time-optimal timing of ``q_1(s) = atan2(y(s), x(s))`` alone, under
  joint 1's velocity and acceleration limits, bounds every path's time from below
  (``ratio_bound``). Where it is near 1 the redundancy cannot shorten the move;
* ``plan_wall_s`` — the wall time of one ``fastest_line`` plan (the search is seconds: it is a
  planner for moves planned ahead);
* ``executed`` — the move of :class:`qpik.motion.ColdStart` with ``planner=fastest_line`` on
  the ideal plant (:func:`experiments.timing_vs_toppra.executed`: sync, line deviation, samples
  over each limit by this experiment's own check), and ``ratio_sync`` = its synchronisation
  time over ``toppra_s``.

``python -m experiments.redundancy_time --out DIR [--quick] [--jobs N] [--backend B]`` (quick:
the default move of each arm). One task per home, checkpointed (a rerun with the same ``--out``
resumes).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from qpik.motion.fastest import faster_plan_steps, fastest_line
from qpik.motion.line import line_joint_path
from qpik.motion.planner import time_optimal_line
from qpik.motion.planning import drain
from qpik.motion.timing import time_optimal
from qpik.robots import DHChain
from qpik.trajectory import segment_distance

from .common import checkpoint_dir, exit_main, markdown_table, parallel
from .timing_vs_toppra import (
    ARMS,
    N_HOMES,
    SEED,
    dense_peaks,
    executed,
    homes,
    toppra_timing,
)

#: the issue's target: median planned duration over toppra on the continuation's path
TARGET_RATIO = 0.92


def azimuth_bound(robot: DHChain, q_home: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> float:
    """The lower bound ``bound_s`` [s] of the paper arm's line ``p0 → p1`` (module doc)."""
    length = float(np.linalg.norm(p1 - p0))
    s = np.linspace(0.0, length, 2001)
    points = p0 + np.outer(s / length, p1 - p0)
    azimuth = np.unwrap(np.arctan2(points[:, 1], points[:, 0]))
    azimuth += np.round((q_home[0] - azimuth[0]) / np.pi) * np.pi  # the home's branch
    lim = robot.limits
    spline = CubicSpline(s, azimuth[:, None])
    plan = time_optimal(spline, length, lim.v_max[:1], lim.a_max[:1], grid=1000)
    return float(plan.duration)


def one_home(arm: str, q_home: list[float], execute: bool) -> dict[str, Any]:
    """The figures of one home (module doc): one task of :func:`run`."""
    make, x_target = ARMS[arm]
    robot, q0, x_t = make(), np.array(q_home), np.array(x_target)
    lim = robot.limits
    line = line_joint_path(robot, q0, x_t)
    row: dict[str, Any] = {"q_home": list(q_home), "feasible": line.feasible}
    if not line.feasible:
        return row
    options = dict(limits=lim, speed_fraction=1.0, min_duration=1e-3)
    reference = toppra_timing(line.spline(), robot)[0]
    default = time_optimal_line(robot, q0, x_t, **options)
    t0 = time.perf_counter()  # fastest_line's work after the continuation
    path, timed, candidates = drain(faster_plan_steps(robot, line, **options))
    wall = time.perf_counter() - t0
    spline = path.spline()
    points = np.array([robot.position(q) for q in path.q_path])
    row.update(
        length_m=line.length,
        toppra_s=reference,
        default_s=default.duration,
        fastest_s=timed.duration,
        ratio_default=default.duration / reference,
        ratio=timed.duration / reference,
        path_search="null space" if path is not line else "continuation",
        candidates=candidates,
        toppra_fastest_s=toppra_timing(spline, robot)[0],
        dense_peaks=dense_peaks(timed.timing.timing, spline, robot),
        line_deviation_m=float(segment_distance(points, line.p0, line.p1).max()),
        plan_wall_s=wall,
    )
    row["ratio_toppra"] = row["toppra_fastest_s"] / reference
    if robot.name == "paper_arm":
        row["bound_s"] = azimuth_bound(robot, q0, line.p0, line.p1)
        row["ratio_bound"] = row["bound_s"] / reference
    if execute:
        row["executed"] = run_ = executed(robot, q0, x_t, planner=fastest_line)
        row["ratio_sync"] = run_["sync_s"] / reference
    return row


def _stats(values: list[float]) -> str:
    if not values:
        return "–"
    return f"{np.median(values):.3f} / {np.min(values):.3f} / {np.max(values):.3f}"


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians and extremes of one arm's feasible homes."""
    ok = [r for r in rows if r["feasible"]]
    runs = [r["executed"] for r in ok if "executed" in r]
    out: dict[str, Any] = {"homes": len(rows), "feasible": len(ok)}
    for key in ("ratio_default", "ratio", "ratio_toppra", "ratio_bound", "ratio_sync"):
        values = [r[key] for r in ok if key in r]
        if values:
            out[key] = {
                "median": float(np.median(values)),
                "min": float(np.min(values)),
                "max": float(np.max(values)),
            }
    out["shorter"] = sum(r["path_search"] == "null space" for r in ok)
    out["peak_max"] = np.max([r["dense_peaks"] for r in ok], axis=0).tolist() if ok else []
    out["plan_line_deviation_max_m"] = max((r["line_deviation_m"] for r in ok), default=0.0)
    out["plan_wall_median_s"] = float(np.median([r["plan_wall_s"] for r in ok])) if ok else 0.0
    out["executed"] = {
        "cases": len(runs),
        "line_deviation_max_m": max((r["line_deviation_m"] for r in runs), default=0.0),
        "violations": sum(sum(r["violations"].values()) for r in runs),
        "converged": sum(r["status"] == "converged" for r in runs),
    }
    return out


def table_markdown(summary: dict[str, dict[str, Any]]) -> str:
    """The summary as a markdown table (ratios: median / min / max over the feasible homes)."""
    head = [
        "arm", "lines", "default / toppra", "fastest / toppra", "toppra on fastest / toppra",
        "lower bound / toppra", "executed sync / toppra", "shorter path found",
        "planned peaks v / a / j", "executed: line dev. max, samples over", "plan wall (median)",
    ]  # fmt: skip
    rows = []
    for arm, s in summary.items():
        ex = s["executed"]
        rows.append(
            [
                arm,
                f"{s['feasible']} of {s['homes']}",
                *(_stats([s[k][q] for q in ("median", "min", "max")]) if k in s else "–"
                  for k in ("ratio_default", "ratio", "ratio_toppra", "ratio_bound", "ratio_sync")),
                f"{s['shorter']}",
                " / ".join(f"{x:.4f}" for x in s["peak_max"]),
                f"{ex['line_deviation_max_m'] * 1e3:.5f} mm, {ex['violations']}"
                f" ({ex['cases']} runs)",
                f"{s['plan_wall_median_s']:.2f} s",
            ]
        )  # fmt: skip
    return markdown_table(head, rows)


def run(
    out_dir: str | Path, quick: bool = False, *, jobs: int = 1, backend: str = "loky", **_: Any
) -> dict[str, Any]:
    """Every home of both arms (module doc), checkpointed under
    ``out_dir/checkpoints/redundancy_time``."""
    out = Path(out_dir)
    count = 0 if quick else N_HOMES
    tasks, names = [], []
    for name, (make, _x) in ARMS.items():
        for q in homes(make(), count, np.random.default_rng(SEED)):
            tasks.append((one_home, (name, q.tolist(), True)))
            names.append(name)
    done = parallel(tasks, jobs, backend, checkpoint=checkpoint_dir(out, "redundancy_time"))
    rows: dict[str, list[dict[str, Any]]] = {name: [] for name in ARMS}
    for name, row in zip(names, done, strict=True):
        rows[name].append(row)
    summary = {name: summarise(group) for name, group in rows.items()}
    markdown = table_markdown(summary)
    (out / "redundancy_time.md").write_text(markdown + "\n")
    paper = summary["paper_arm"].get("ratio", {"median": float("nan")})
    verdict = "met" if paper["median"] <= TARGET_RATIO else "not met"
    lines = [
        f"paper arm: median planned duration {paper['median']:.3f} x toppra on the "
        f"continuation's path (target <= {TARGET_RATIO}: {verdict})",
        *markdown.splitlines(),
    ]
    return {"summary": lines, "per_arm": summary, "cases": rows, "markdown": markdown}


if __name__ == "__main__":
    exit_main(run, "redundancy_time")
