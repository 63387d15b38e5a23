"""Monte Carlo over random home poses: success rate and distributions per method.

``N`` home poses ``q_home ~ U([-π/2, π/2]^5)`` (seeded ``np.random.default_rng(seed)``), each run
with every method on the default scenario (same trajectory, noise, lag, limits), tracking for
``tracking`` seconds after the handover. Per method:

* **success** — the run synchronises (the true error stays below 0.1 mm from some time to the
  end) *and* no commanded sample exceeds the velocity or acceleration limit;
* distributions (median, 90th percentile, max) of the peak commanded speed [rad/s], peak
  commanded acceleration [rad/s²] and max deviation from the straight line during the
  transition [mm];
* bound violations: share of runs with any commanded velocity / acceleration / position sample
  over its limit, and the mean count of such samples;
* fallbacks: the runs that took one (:func:`fallbacks`: the cold start's joint-space move when
  the line is infeasible, or a step whose QP fell back), counted, and every statistic above
  again apart over the line moves and over the runs with a fallback (the table and the figure
  show them apart).

Each finished task is saved as it lands under ``OUT/checkpoints/monte_carlo``; a rerun with the
same ``--out`` resumes (:mod:`experiments.checkpoint`).

Every (pose, method) pair is one task, so the experiment runs unchanged on a cluster:
``--backend dask`` (with ``DASK_SCHEDULER_ADDRESS`` set to the scheduler, or a local cluster) or
``--backend ray`` (with ``RAY_ADDRESS``, or a local instance), see :mod:`experiments.cluster`
and ``docs/cluster.md``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from .checkpoint import RunInterrupted
from .common import (
    add_common_args,
    checkpoint_dir,
    default_scenario,
    fmt,
    markdown_table,
    metrics_dict,
    parallel,
    progress,
    save_figure,
    simulate_one,
    style,
    write_json,
)

METHODS = ("qpik", "paper", "quintic", "ruckig", "lm", "mink")
QUICK_METHODS = ("qpik", "paper", "lm")
N_FULL, N_QUICK = 8, 2  # default pose counts (the full run must stay under 5 min on 2 cores)
HOME_RANGE = np.pi / 2  # [rad], q_home ~ U(-HOME_RANGE, HOME_RANGE) per joint
SEED = 7


def one_run(
    q_home: list[float], method: str, tracking: float, time_cap: float | None = None
) -> dict[str, Any]:
    """Simulate ``method`` from ``q_home`` [rad] and return the numbers of the module doc
    (``time_cap`` [s] overrides the cold start's hard cap)."""
    cap = {} if time_cap is None else {"time_cap": time_cap}
    sc = default_scenario(
        cold_start={"q_home": q_home, **cap},
        tracking={"duration": tracking},
        metrics={"window_skip": min(0.3, tracking / 2)},
    )
    t0 = time.perf_counter()
    r = simulate_one(sc, method)
    if r.log is None:
        return {"method": method, "skipped": r.skipped}
    m = metrics_dict(r.log, sc)
    o = m["over_limits"]
    return {
        "method": method,
        "q_home": q_home,
        "distance_m": float(np.linalg.norm(r.log.x_home - r.log.x_start)),
        "synchronised": m["sync_time"] is not None,
        "peak_speed": m["peak_speed_cmd"],
        "peak_accel": m["peak_accel_cmd"],
        "line_deviation": m["max_path_deviation"],
        "over_velocity": o.get("velocity_commanded", 0),
        "over_acceleration": o.get("acceleration_commanded", 0),
        "over_position": o.get("position_commanded", 0) + o.get("position_actual", 0),
        "handover_time": m["handover_time"],
        "tracking_rms": m["tracking_rms_true"],
        "fallback": fallbacks(r.log),
        "wall_time": time.perf_counter() - t0,
    }


def fallbacks(log: Any) -> list[str]:
    """The fallbacks a run took: ``joint_space`` (the line was infeasible, the cold start moved
    in joint space) and ``solver`` (some step's status is ``fallback``); empty for a line move
    with every QP solved."""
    out = []
    if log.info.get("fallback"):
        out.append("joint_space")
    if np.any(np.asarray(log.status) == "fallback"):
        out.append("solver")
    return out


def _dist(x: list[float]) -> dict[str, float | None]:
    a = np.asarray([v for v in x if v is not None], dtype=float)
    if a.size == 0:
        return {"median": None, "p90": None, "max": None}
    return {
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "max": float(np.max(a)),
    }


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Per method: success rate, distributions and violation statistics over every run, the
    number of runs that took a fallback (:func:`fallbacks`), and the same statistics apart over
    the line moves (``line_moves``) and over the runs with a fallback (``with_fallback``)."""
    out: dict[str, Any] = {}
    for method in dict.fromkeys(r["method"] for r in runs):
        rs = [r for r in runs if r["method"] == method and "skipped" not in r]
        if not rs:
            out[method] = {"skipped": next(r["skipped"] for r in runs if r["method"] == method)}
            continue
        took = [r for r in rs if r.get("fallback")]
        line = [r for r in rs if not r.get("fallback")]
        out[method] = {
            **_stats(rs),
            "fallback_runs": len(took),
            "fallback_kinds": {
                k: sum(k in r["fallback"] for r in took) for k in ("joint_space", "solver")
            },
            "line_moves": _stats(line) if line else None,
            "with_fallback": _stats(took) if took else None,
        }
    return out


def _stats(rs: list[dict[str, Any]]) -> dict[str, Any]:
    """Success rate, distributions and violation statistics of the runs ``rs``."""
    va = [r["over_velocity"] + r["over_acceleration"] == 0 for r in rs]
    sync = [r["synchronised"] for r in rs]
    return {
        "runs": len(rs),
        "success_rate": float(np.mean([s and v for s, v in zip(sync, va, strict=True)])),
        "sync_rate": float(np.mean(sync)),
        "within_va_limits_rate": float(np.mean(va)),
        "peak_speed": _dist([r["peak_speed"] for r in rs]),
        "peak_accel": _dist([r["peak_accel"] for r in rs]),
        "line_deviation": _dist([r["line_deviation"] for r in rs]),
        "runs_over_velocity": float(np.mean([r["over_velocity"] > 0 for r in rs])),
        "runs_over_acceleration": float(np.mean([r["over_acceleration"] > 0 for r in rs])),
        "runs_over_position": float(np.mean([r["over_position"] > 0 for r in rs])),
        "mean_over_velocity_samples": float(np.mean([r["over_velocity"] for r in rs])),
        "mean_over_acceleration_samples": float(np.mean([r["over_acceleration"] for r in rs])),
    }


def _row(name: str, s: dict[str, Any], fallback: str) -> list[str]:
    return [
        name,
        f"{s['success_rate']:.0%} ({s['runs']} runs)",
        fallback,
        f"{s['sync_rate']:.0%}",
        f"{fmt(s['peak_speed']['median'])} / {fmt(s['peak_speed']['max'])}",
        f"{fmt(s['peak_accel']['median'])} / {fmt(s['peak_accel']['max'])}",
        f"{fmt(s['line_deviation']['median'], scale=1e3)} / "
        f"{fmt(s['line_deviation']['max'], scale=1e3)}",
        f"{s['runs_over_velocity']:.0%} / {s['runs_over_acceleration']:.0%}",
        f"{s['runs_over_position']:.0%}",
    ]


def table_markdown(summary: dict[str, Any]) -> str:
    """One row per method over its line moves (the runs without a fallback), and, for a method
    some of whose runs took a fallback, a row of those runs apart."""
    rows = []
    for m, s in summary.items():
        if "skipped" in s:
            rows.append([m, s["skipped"]] + ["-"] * 7)
            continue
        kinds = ", ".join(f"{v} {k.replace('_', '-')}" for k, v in s["fallback_kinds"].items() if v)
        took = f"{s['fallback_runs']} of {s['runs']}" + (f" ({kinds})" if kinds else "")
        if s["line_moves"] is not None:
            rows.append(
                _row(f"{m} (line moves)" if s["fallback_runs"] else m, s["line_moves"], took)
            )
        if s["with_fallback"] is not None:
            rows.append(_row(f"{m}, runs with a fallback", s["with_fallback"], took))
    return markdown_table(
        [
            "method",
            "success",
            "runs with a fallback",
            "synchronised",
            "peak |q̇| median / max [rad/s]",
            "peak |q̈| median / max [rad/s²]",
            "line deviation median / max [mm]",
            "runs over v / a limit",
            "runs over q limit",
        ],
        rows,
    )


def _figure(runs: list[dict[str, Any]], summary: dict[str, Any], out: Path) -> str:
    """Box plots per method: its line moves, and apart its runs with a fallback (if any)."""
    groups: list[tuple[str, str, list[dict[str, Any]]]] = []  # (label, method, runs)
    for m, s in summary.items():
        if "skipped" in s:
            continue
        rs = [r for r in runs if r["method"] == m and "skipped" not in r]
        line = [r for r in rs if not r.get("fallback")]
        took = [r for r in rs if r.get("fallback")]
        if line:
            groups.append((f"{m}, line moves ({len(line)})" if took else m, m, line))
        if took:
            groups.append((f"{m}, fallback ({len(took)})", m, took))
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    for ax, key, scale, label in (
        (axes[0], "peak_speed", 1.0, "peak |q̇| commanded [rad/s]"),
        (axes[1], "peak_accel", 1.0, "peak |q̈| commanded [rad/s²]"),
        (axes[2], "line_deviation", 1e3, "max deviation from the line [mm]"),
    ):
        data = [[max(r[key] * scale, 1e-6) for r in rs] for _, _, rs in groups]
        parts = ax.boxplot(data, orientation="horizontal", whis=(0, 100))
        for patch, (_, m, _) in zip(parts["boxes"], groups, strict=True):
            patch.set_color(style(m)["color"])
        ax.set_yticks(range(1, len(groups) + 1), [g[0] for g in groups], fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel(label + " (log)")
        ax.grid(True, axis="x", alpha=0.3)
    n = max((s["runs"] for s in summary.values() if "skipped" not in s), default=0)
    fig.suptitle(
        f"Monte Carlo over {n} random home poses q_home ~ U(±π/2)⁵ (whiskers: min-max; "
        "runs with a fallback apart, their count in brackets)",
        fontsize=10,
    )
    fig.tight_layout()
    return save_figure(fig, out, "monte_carlo")


def run(
    out_dir: str | Path,
    quick: bool = False,
    *,
    jobs: int = 1,
    backend: str = "loky",
    n: int | None = None,
    seed: int = SEED,
    methods: tuple[str, ...] | None = None,
    **_: Any,
) -> dict[str, Any]:
    """``n`` random home poses x every method (module doc); ``n`` defaults to 2 quick, 8 full.

    ``quick`` also restricts the methods to :data:`QUICK_METHODS` and caps the cold start at 3 s.
    """
    out = Path(out_dir)
    n = (N_QUICK if quick else N_FULL) if n is None else n
    methods = (QUICK_METHODS if quick else METHODS) if methods is None else methods
    tracking = 0.3 if quick else 0.4
    time_cap = 3.0 if quick else None
    rng = np.random.default_rng(seed)
    homes = rng.uniform(-HOME_RANGE, HOME_RANGE, (n, 5))
    tasks = [(one_run, (q.tolist(), m, tracking, time_cap)) for q in homes for m in methods]
    runs = parallel(tasks, jobs, backend, checkpoint=checkpoint_dir(out, "monte_carlo"))
    summary = summarise(runs)
    return {
        "n": n,
        "seed": seed,
        "home_range_rad": HOME_RANGE,
        "tracking_s": tracking,
        "time_cap_s": time_cap if time_cap is not None else default_scenario().cold_start.time_cap,
        "methods": list(methods),
        "summary": summary,
        "runs": runs,
        "markdown": table_markdown(summary),
        "figures": [_figure(runs, summary, out)],
    }


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--out DIR [--quick] [--n N] [--seed S] [--jobs J] [--backend B]``."""
    parser = argparse.ArgumentParser(prog="python -m experiments.monte_carlo", description=__doc__)
    add_common_args(parser, default_out="results/monte_carlo")
    parser.add_argument("--n", type=int, default=None, help="number of home poses")
    parser.add_argument("--seed", type=int, default=SEED, help="seed of the home poses")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    with progress("monte_carlo", args.quiet) as lines:
        lines.start("monte_carlo")
        try:
            res = run(
                args.out, args.quick, jobs=args.jobs, backend=args.backend, n=args.n, seed=args.seed
            )
        except RunInterrupted as exc:
            lines.end("monte_carlo", "failed")
            print(f"monte_carlo: {exc}", file=sys.stderr)
            return 1
        lines.end("monte_carlo")
    write_json(Path(args.out) / "monte_carlo.json", res)
    print(f"monte_carlo: {time.perf_counter() - t0:.1f} s, N = {res['n']}")
    print(res["markdown"])
    return 0


if __name__ == "__main__":  # the imported module's main: its tasks pickle by reference
    from experiments.monte_carlo import main as _main

    sys.exit(_main())
