"""Table 3 of the paper: sensitivity of the Cold-Start to the damping λ, under two unit readings.

The paper gives λ ∈ {1e-4, 1e-3, 1e-2, 1e-1} with no length unit. λ has the units of ``J``
(docs/design.md §1), so its meaning depends on the length unit of the model:

* ``mm`` reading — the model in millimetres: ``λ`` mm, i.e. ``λ · 1e-3`` m in SI;
* ``m`` reading — the model in metres: ``λ`` m as is (qpik's convention).

For each reading and λ (the paper's method, :mod:`baselines.paper`, with λ as both the static
and the tracking damping):

* **iterations to 0.1 mm** — the static cold start from ``q_home`` (0.5 rad on every joint),
  ``k = 0.05`` in SI (its effect is below 1e-5 rad per iteration), with the iteration cap raised
  from the paper's 20 to 100 because the paper's own table reports 35 iterations;
* **peak velocity** — ``max |q̇|`` commanded over the whole tracking phase [rad/s];
* **steady-state error** — RMS of the true error ``‖x_d − x(q_act)‖`` over the tracking window
  (``[0.5 s, end]`` after the handover; ``[0.25 s, 0.5 s]`` with ``--quick``) [mm], and
  its maximum;
* **acceleration RMS** — RMS of the commanded joint accelerations in the window [rad/s²], a
  measure of the chattering the paper mentions.

Tracking starts with the arm at rest at ``q*`` (the paper: "q* is utilized as the starting state
for the dynamic integration loop"), with the trajectory clock at full speed, under the paper's
noise (σ = 0.5 mm) and lag (T_d = 5 ms). Feedback: the raw noisy measurement (the paper's
literal setting, ``estimator = "measurement"``) and, for comparison, qpik's fusion estimate.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from qpik.cold_start import static_cold_start

from .common import (
    accelerations,
    default_scenario,
    exit_main,
    fmt,
    markdown_table,
    metrics_dict,
    run_methods,
    save_figure,
)

LAMBDAS = (1e-4, 1e-3, 1e-2, 1e-1)
READINGS = {"mm": 1e-3, "m": 1.0}  # metres per unit of the model's length
ESTIMATORS = ("measurement", "fusion")
ITERATION_CAP = 100
#: the paper's Table 3: λ -> (iterations, peak velocity [rad/s], steady-state error [mm])
PAPER_TABLE3 = {
    1e-4: (12, 0.28, 0.25),
    1e-3: (15, 0.22, 0.12),
    1e-2: (18, 0.18, 0.04),
    1e-1: (35, 0.12, 0.18),
}


def _tracking_numbers(log: Any, window_skip: float) -> dict[str, float]:
    h = log.handover_index
    win = log.t[: log.n_steps] >= log.handover_time + window_skip - 1e-12
    acc = accelerations(log)
    err = np.linalg.norm(log.error_true, axis=1)
    win_s = log.t >= log.handover_time + window_skip - 1e-12
    return {
        "initial_speed": float(np.max(np.abs(log.v_cmd[h]))),
        "peak_accel": float(np.max(np.abs(acc[h:]))),
        "peak_speed": float(np.max(np.abs(log.v_cmd[h:]))),
        "peak_speed_window": float(np.max(np.abs(log.v_cmd[win]))),
        "steady_error_rms": float(np.sqrt(np.mean(err[win_s] ** 2))),
        "steady_error_max": float(np.max(err[win_s])),
        "accel_rms_window": float(np.sqrt(np.mean(acc[win] ** 2))),
    }


def run(
    out_dir: str | Path, quick: bool = False, *, jobs: int = 1, backend: str = "loky", **_: Any
) -> dict[str, Any]:
    """Table 3 under the ``mm`` and ``m`` readings of λ (module doc)."""
    out = Path(out_dir)
    base = default_scenario(
        tracking={"duration": 0.5 if quick else 2.0},
        metrics={"window_skip": 0.25 if quick else 0.5},
    )
    robot = base.build_robot()
    q_home = base.home(robot)
    x0 = np.asarray(base.trajectory.start)
    cs = base.cold_start
    rows: dict[str, list[dict[str, Any]]] = {}
    tasks = []
    for reading, unit in READINGS.items():
        rows[reading] = []
        for lam in LAMBDAS:
            lam_si = lam * unit
            res = static_cold_start(
                robot,
                q_home,
                x0,
                damping=lam_si,
                nullspace_gain=cs.static_nullspace_gain,
                tolerance=cs.tolerance,
                max_iterations=ITERATION_CAP,
            )
            row = {
                "lambda": lam,
                "lambda_m": lam_si,
                "iterations": res.iterations,
                "converged": res.converged,
                "final_error_m": res.final_error,
                "paper": dict(
                    zip(
                        ("iterations", "peak_speed", "steady_error_mm"),
                        PAPER_TABLE3[lam],
                        strict=True,
                    )
                ),
            }
            rows[reading].append(row)
            for est in ESTIMATORS:
                sc = base.replace(
                    method="paper",
                    controller={"damping": lam_si},
                    cold_start={"static_damping": lam_si, "q_home": res.q_star.tolist()},
                    plant={"estimator": est},
                )
                tasks.append((f"{reading}|{lam}|{est}", "paper", sc))
    runs = run_methods(base, tasks, jobs=jobs, backend=backend)
    skip = base.metrics.window_skip
    for reading, rlist in rows.items():
        for row in rlist:
            for est in ESTIMATORS:
                log = runs[f"{reading}|{row['lambda']}|{est}"].log
                assert log is not None  # the paper method has no optional dependency
                row[est] = _tracking_numbers(log, skip)
                row[est]["over_limits"] = metrics_dict(log, base)["total_over_limits"]
    figures = [_figure(rows, out)]
    return {
        "lambdas": list(LAMBDAS),
        "readings": {k: f"λ in {k} (λ·{v:g} m in SI)" for k, v in READINGS.items()},
        "iteration_cap": ITERATION_CAP,
        "tracking_duration_s": base.tracking.duration,
        "window_skip_s": skip,
        "rows": rows,
        "markdown": table_markdown(rows),
        "figures": figures,
    }


def table_markdown(rows: dict[str, list[dict[str, Any]]]) -> str:
    """Table 3, ours beside the paper's, one line per (reading, λ)."""
    header = [
        "reading",
        "λ",
        "λ [m]",
        "iterations (paper)",
        "peak |q̇| [rad/s] meas. fb (paper)",
        "steady RMS error [mm] meas. fb (paper)",
        "peak |q̇| [rad/s] fusion fb",
        "steady RMS error [mm] fusion fb",
        "accel RMS [rad/s²] meas. / fusion",
    ]
    body = []
    for reading, rlist in rows.items():
        for r in rlist:
            p, m, f = r["paper"], r["measurement"], r["fusion"]
            body.append(
                [
                    reading,
                    f"{r['lambda']:g}",
                    f"{r['lambda_m']:g}",
                    f"{r['iterations']} ({p['iterations']})",
                    f"{fmt(m['peak_speed'])} ({p['peak_speed']:g})",
                    f"{fmt(m['steady_error_rms'], scale=1e3)} ({p['steady_error_mm']:g})",
                    fmt(f["peak_speed"]),
                    fmt(f["steady_error_rms"], scale=1e3),
                    f"{fmt(m['accel_rms_window'])} / {fmt(f['accel_rms_window'])}",
                ]
            )
    return markdown_table(header, body)


def _figure(rows: dict[str, list[dict[str, Any]]], out: Path) -> str:
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    lam = np.array(LAMBDAS)
    paper = np.array([PAPER_TABLE3[x] for x in LAMBDAS])
    for reading, marker, color in (("mm", "s", "tab:blue"), ("m", "o", "tab:orange")):
        r = rows[reading]
        its = [x["iterations"] for x in r]
        axes[0].plot(lam, its, marker=marker, color=color, label=f"ours, λ in {reading}")
        for est, ls in (("measurement", "-"), ("fusion", "--")):
            if est not in r[0]:
                continue
            kw = {"marker": marker, "ls": ls, "color": color}
            lab = f"ours, λ in {reading}, {est} feedback"
            axes[1].plot(lam, [x[est]["peak_speed"] for x in r], label=lab, **kw)
            axes[2].plot(lam, [x[est]["steady_error_rms"] * 1e3 for x in r], label=lab, **kw)
    for ax, col, ylabel in zip(
        axes,
        range(3),
        ("iterations to 0.1 mm", "peak |q̇| in tracking [rad/s]", "steady RMS error [mm]"),
        strict=True,
    ):
        ax.plot(lam, paper[:, col], "k*", ms=10, label="paper Table 3")
        ax.set_xscale("log")
        ax.set_xlabel("λ (unit per reading)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[1].set_yscale("log")
    axes[2].set_yscale("log")
    axes[2].legend(fontsize=6, loc="upper left")
    axes[0].legend(fontsize=6, loc="upper left")
    fig.suptitle(
        "Paper Table 3: damping sensitivity under σ = 0.5 mm noise, T_d = 5 ms", fontsize=10
    )
    fig.tight_layout()
    return save_figure(fig, out, "table3_damping")


if __name__ == "__main__":
    exit_main(run, "damping_table")
