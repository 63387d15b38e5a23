"""Planned duration of the straight-line cold start: time-optimal timing vs toppra vs today's.

For each home pose the joint path ``q(s)`` of the line ``x(q_home) → x_start`` is the one the
cold start plans (:func:`qpik.cold_start.plan_transition`: limit-aware IK continuation at 129
points, cubic spline). On that same path, under the same joint limits, three planned durations:

* ``time_optimal`` — :func:`qpik.motion.timing.time_optimal` (full velocity and acceleration
  limits; ``_jerk``: also the jerk limit, switching points smoothed);
* ``toppra`` — ``toppra.algorithm.TOPPRA`` with ``JointVelocityConstraint`` and
  ``JointAccelerationConstraint`` on the same grid (1000 intervals), rest to rest;
* ``plan_transition`` — the slowness-weighted minimum-jerk timing with the configured
  ``speed_fraction`` (0.8), :attr:`~qpik.cold_start.TransitionPlan.duration`.

Cases: the paper arm's default move (``q_home`` = 0.5 rad on every joint to (70, 30, 60) mm)
and 20 homes uniform in ``[−π/2, π/2]⁵`` (seed :data:`SEED`); the Panda from its "ready" pose
and 20 homes uniform in its joint range shrunk by 0.2 rad, to (0.45, 0.10, 0.45) m. Homes whose
line is infeasible within the position limits (the cold start then moves in joint space) are
counted and left out of the ratios. Reported: the ratios to toppra (median and max), the
largest planned joint velocity, acceleration and jerk over the limits on 20 001 samples of
each plan (chain rule through ``q(s)``, jerk by finite differences of ``q̈``), and the median
(and smallest) wall time of one plan. Planned durations only: the executed closed-loop
duration is the controller's.

``python -m experiments.timing_vs_toppra --out DIR [--quick]`` (quick: 3 homes per arm).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from qpik.cold_start import plan_transition
from qpik.motion.timing import PathTiming, time_optimal
from qpik.robots import DHChain, panda, paper_arm
from qpik.sim.scenario import ColdStartConfig

from .common import exit_main, markdown_table, save_figure
from .panda_limits import MC_MARGIN, READY, WORKSPACE_TRAJECTORY

SEED = 12
N_HOMES, N_HOMES_QUICK = 20, 3
GRID = 1000  # grid intervals of time_optimal and toppra
REPEATS = 5  # plans per case for the median wall time
DENSE = 20001  # samples of the independent limit check
PAPER_START = (0.070, 0.030, 0.060)  # [m], the default trajectory's start


def _toppra(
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


def one_case(robot: DHChain, q_home: np.ndarray, x_start: np.ndarray) -> dict[str, Any]:
    """Durations and wall times of one home (module doc)."""
    speed_fraction = ColdStartConfig().speed_fraction
    current = plan_transition(robot, q_home, x_start, speed_fraction=speed_fraction)
    row: dict[str, Any] = {
        "q_home": q_home.tolist(),
        "length_m": current.length,
        "feasible": current.feasible,
        "plan_transition_s": current.duration,
    }
    if not current.feasible:
        return row
    s = np.linspace(0.0, current.length, current.q_path.shape[0])
    spline = CubicSpline(s, current.q_path)
    plain, wall, wall_min = _ours(spline, robot, jerk=False)
    smooth, wall_jerk, wall_jerk_min = _ours(spline, robot, jerk=True)
    reference, grid, sd_ref, wall_ref, peaks_ref = _toppra(spline, robot)
    row.update(
        time_optimal_s=plain.duration,
        time_optimal_jerk_s=smooth.duration,
        toppra_s=reference,
        ratio=plain.duration / reference,
        ratio_jerk=smooth.duration / reference,
        ratio_plan_transition=current.duration / reference,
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
    row["_curves"] = (spline, plain, smooth, current, grid, sd_ref)
    return row


def _homes(robot: DHChain, count: int, rng: np.random.Generator) -> list[np.ndarray]:
    lim = robot.limits
    if robot.name == "paper_arm":
        return [np.full(5, 0.5), *rng.uniform(-np.pi / 2, np.pi / 2, (count, 5))]
    lo, hi = lim.q_min + MC_MARGIN, lim.q_max - MC_MARGIN
    return [np.array(READY), *rng.uniform(lo, hi, (count, robot.n))]


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Median and max of each ratio over the feasible rows, and the median wall times [s]."""
    ok = [r for r in rows if r["feasible"] and np.isfinite(r["toppra_s"])]
    out: dict[str, Any] = {"cases": len(rows), "feasible": len(ok)}
    for key in ("ratio", "ratio_jerk", "ratio_plan_transition"):
        vals = np.array([r[key] for r in ok])
        out[key] = {"median": float(np.median(vals)), "max": float(np.max(vals))}
    for key in ("wall_s", "wall_jerk_s", "wall_min_s", "wall_jerk_min_s", "wall_toppra_s"):
        out[key] = float(np.median([r[key] for r in ok]))
    out["dense_peaks"] = np.max([r["dense_peaks"] for r in ok], axis=0).tolist()
    for key in ("dense_peaks_jerk", "dense_peaks_toppra"):
        out[key] = np.max([r[key] for r in ok], axis=0).tolist()
    return out


def _figure(row: dict[str, Any], rows: dict[str, list[dict[str, Any]]], out: Path) -> str:
    """Phase plane of the default move and the ratios of every case."""
    import matplotlib.pyplot as plt

    _, plain, smooth, current, grid, sd_ref = row["_curves"]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    mm = 1e3
    ax.plot(plain.s_grid * mm, plain.sdot_limit * mm, "k:", label="velocity limit curve")
    ax.plot(grid * mm, sd_ref * mm, lw=3, alpha=0.4, label=f"toppra {row['toppra_s']:.3f} s")
    ax.plot(plain.s_grid * mm, plain.sdot_grid * mm, label=f"time_optimal {plain.duration:.3f} s")
    t = np.linspace(0.0, smooth.duration, 2001)
    s, sd, _ = smooth.sample(t)
    ax.plot(s * mm, sd * mm, "--", label=f"time_optimal + jerk {smooth.duration:.3f} s")
    arc = np.array([current.segment.arc(float(ti)) for ti in np.linspace(0, current.duration, 801)])
    ax.plot(arc[:, 0] * mm, arc[:, 1] * mm, label=f"plan_transition {current.duration:.3f} s")
    top = 1.3 * float(np.nanmax(sd_ref)) * mm
    ax.set(xlabel="s [mm]", ylabel="ṡ [mm/s]", ylim=(0, top), title="paper arm, default move")
    ax.legend(fontsize=7)
    for k, (name, group) in enumerate(rows.items()):
        ok = [r for r in group if r["feasible"]]
        for j, key in enumerate(("ratio", "ratio_jerk", "ratio_plan_transition")):
            x = 3 * k + j + np.zeros(len(ok))
            bx.plot(x, [r[key] for r in ok], "o", ms=3, color=f"C{j}", label=None if k else key)
        bx.text(3 * k + 1, 0.05, name, ha="center")
    bx.axhline(1.0, color="k", lw=0.5)
    bx.axhline(1.1, color="k", lw=0.5, ls="--")
    bx.set(ylabel="planned duration / toppra", xticks=[], ylim=(0, None))
    bx.legend(fontsize=7)
    return save_figure(fig, out, "timing_vs_toppra")


def table_markdown(summary: dict[str, dict[str, Any]]) -> str:
    """One line per arm: ratios to toppra (median / max) and median wall time per plan."""
    body = []
    for name, s in summary.items():
        cells = [f"{s[k]['median']:.3f} / {s[k]['max']:.3f}" for k in ("ratio", "ratio_jerk")]
        p = s["ratio_plan_transition"]
        body.append(
            [
                name,
                f"{s['feasible']} / {s['cases']}",
                *cells,
                f"{p['median']:.2f} / {p['max']:.2f}",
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
        "feasible lines",
        "time_optimal / toppra (median / max)",
        "with jerk / toppra",
        "plan_transition / toppra",
        "peak v / a (dense)",
        "with jerk: peak v / a / j (dense)",
        "toppra: peak v / a (dense)",
        "wall per plan [ms]: median (min)",
        "with jerk [ms]",
        "toppra wall [ms]",
    ]
    return markdown_table(header, body)


def run(out_dir: str | Path, quick: bool = False, **_: Any) -> dict[str, Any]:
    """Every case of both arms (module doc)."""
    out = Path(out_dir)
    count = N_HOMES_QUICK if quick else N_HOMES
    arms = {
        "paper_arm": (paper_arm(), np.array(PAPER_START)),
        "panda": (panda(), np.array(WORKSPACE_TRAJECTORY["start"])),
    }
    rows: dict[str, list[dict[str, Any]]] = {}
    for name, (robot, x_start) in arms.items():
        rng = np.random.default_rng(SEED)
        rows[name] = [one_case(robot, q, x_start) for q in _homes(robot, count, rng)]
    summary = {name: summarise(group) for name, group in rows.items()}
    figure = _figure(rows["paper_arm"][0], rows, out)
    default = {k: v for k, v in rows["paper_arm"][0].items() if k != "_curves"}
    for group in rows.values():
        for r in group:
            r.pop("_curves", None)
    markdown = table_markdown(summary)
    (out / "timing_vs_toppra.md").write_text(markdown + "\n")
    lines = [
        f"default move: time_optimal {default['time_optimal_s']:.4f} s (jerk "
        f"{default['time_optimal_jerk_s']:.4f} s), toppra {default['toppra_s']:.4f} s, "
        f"plan_transition {default['plan_transition_s']:.4f} s",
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
