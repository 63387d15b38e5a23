"""Figures 3-9 of the paper, measured: once with the paper's methods, once with every method.

Scenario: the packaged default (``qpik/data/default.toml``: Table 1 arm, ``q_home`` = 0.5 rad on
all five joints, ellipse 20 x 10 mm in the plane z = 60 mm starting at (70, 30, 60) mm, period
5 s, dt = 1 ms, actuator lag T_d = 5 ms, sensor noise σ = 0.5 mm, K = 50 /s), with the tracking
phase lasting one full period (5 s, the span of the paper's Fig. 8; 0.6 s with ``--quick``).

Methods (:mod:`baselines`, :mod:`qpik.sim.simulate`): the paper's three, ``paper`` (static DLS cold
start, then the commanded position jumps to ``q*`` in one step), ``lm`` (direct LM IK every step
from ``q_home``), ``quintic`` (joint-space quintic to ``q*``); and ``qpik`` (our bounded motion
cold start + QP tracking), ``paper_motion``, ``lm_loop``, ``ruckig``, ``mink``. Two variants:
``qpik_no_nullspace`` (cold-start null-space gain 0, for Fig. 7) and ``paper_measurement``
(the paper's method fed back the raw noisy measurement instead of the fusion estimate).
``--quick`` leaves out ``paper_motion``, ``lm_loop`` and ``qpik_no_nullspace`` (CI time).

The static iterations of the paper's cold start (Figs. 6-7, paper versions) are run directly
(:func:`qpik.cold_start.static_cold_start`) under several readings of its null-space gain
``k = 0.05``, see :func:`static_readings`.

Output: ``fig3_paper.png`` ... ``fig9_paper.png`` and ``fig3_all.png`` ... ``fig9_all.png``, and
``motion_qpik.gif``: the arm moving in the ``qpik`` run (:func:`qpik.viz.animate_log`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from qpik.cold_start import static_cold_start
from qpik.sim.log import Phase, SimLog
from qpik.sim.metrics import transition_slice
from qpik.sim.scenario import Scenario
from qpik.trajectory import segment_distance
from qpik.viz.animate import animate_log

from .common import (
    ALL_METHODS,
    PAPER_METHODS,
    PAPER_REACH,
    accelerations,
    default_scenario,
    exit_main,
    metrics_dict,
    parallel,
    run_methods,
    save_figure,
    style,
)

#: methods left out of ``--quick`` runs (CI), with the ``qpik_no_nullspace`` variant
QUICK_SKIP = ("paper_motion", "lm_loop")
L3 = PAPER_REACH**3  # [m³], the normalising volume of the w / L³ reading
FLOOR = 1e-6  # lower clip of log-scale plots (values below are drawn at the floor)
ANIMATION = "motion_qpik.gif"  # the qpik run drawn moving


def figure_scenario(quick: bool) -> Scenario:
    """The default scenario with one full ellipse period of tracking (0.6 s when ``quick``)."""
    sc = default_scenario()
    duration = 0.6 if quick else sc.trajectory.period
    return sc.replace(tracking={"duration": duration})


# ----------------------------------------------------------------------- static readings
def static_readings(scenario: Scenario) -> dict[str, dict[str, Any]]:
    """The paper's static cold start under readings of its ``λ = 0.01`` and ``k = 0.05``.

    * ``si`` — lengths in m: ``λ = 0.01 m``, ``k = 0.05 rad per (m³/rad)`` (the default).
    * ``no_nullspace`` — the same without the null-space term (``k = 0``).
    * ``normalised`` — lengths in units of the reach ``L = 135 mm``: in SI this is
      ``λ = 0.01 L`` and ``k = 0.05 / L³``.
    * ``normalised_20`` — the same, forced to run all 20 iterations (``ε → 0``): the most the
      null-space term can do within the paper's iteration cap.
    * ``mm`` — lengths in mm: ``λ = 0.01 mm``, ``k = 0.05 rad per (mm³/rad) = 0.05e9`` in SI.
    """
    robot = scenario.build_robot()
    q0 = scenario.home(robot)
    x0 = np.asarray(scenario.trajectory.start)
    cs = scenario.cold_start
    lam, k = cs.static_damping, cs.static_nullspace_gain
    specs = {
        "si": (lam, k, cs.tolerance),
        "no_nullspace": (lam, 0.0, cs.tolerance),
        "normalised": (lam * PAPER_REACH, k / L3, cs.tolerance),
        "normalised_20": (lam * PAPER_REACH, k / L3, 1e-300),
        "mm": (lam * 1e-3, k * 1e9, cs.tolerance),
    }
    out = {}
    for name, (lam_si, k_si, tol) in specs.items():
        with np.errstate(all="ignore"):
            res = static_cold_start(
                robot,
                q0,
                x0,
                damping=lam_si,
                nullspace_gain=k_si,
                tolerance=tol,
                max_iterations=cs.max_iterations,
            )
            hist = np.asarray(res.q_history)
            w = [robot.manipulability(q) if np.all(np.isfinite(q)) else math.nan for q in hist]
        out[name] = {
            "damping_m": lam_si,
            "nullspace_gain_si": k_si,
            "iterations": res.iterations,
            "status": res.status.value,
            "errors_m": res.errors.tolist(),
            "w_m3": w,
            "w_before_m3": w[0],
            "w_after_m3": w[-1],
            "max_dq_rad": float(np.max(np.abs(np.diff(hist, axis=0)))) if len(hist) > 1 else 0.0,
            "q_star": hist[-1].tolist(),
        }
    return out


# ----------------------------------------------------------------------- helpers
def deviation_series(log: SimLog, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """``(t, d)``: distance [m] of the actual end effector from the straight segment
    ``x(q_home) → x_start`` over the transition as :mod:`qpik.sim.metrics` defines it (until the
    arm first arrives within ``tol`` after the handover)."""
    sl = transition_slice(log, tol)
    return log.t[sl], segment_distance(log.x_act[sl], log.x_home, log.x_start)


def _legend(ax: Any, loc: str) -> None:
    # an explicit location: loc="best" searches every data point and is slow on long series
    ax.legend(fontsize=7, loc=loc)


def _secondary_w_axis(ax: Any) -> None:
    """Right axis: the same manipulability in cm³ (left axis is w / L³)."""
    sec = ax.secondary_yaxis("right", functions=(lambda y: y * L3 * 1e6, lambda y: y / L3 / 1e6))
    sec.set_ylabel("w [cm³]")


def _methods(logs: dict[str, SimLog], which: str, extra: tuple[str, ...] = ()) -> list[str]:
    names = PAPER_METHODS if which == "paper" else (*ALL_METHODS, *extra)
    return [m for m in names if m in logs]


def _title(ax: Any, fig_no: int, text: str, which: str) -> None:
    suffix = "paper's methods" if which == "paper" else "with qpik and other baselines"
    ax.set_title(f"Paper Fig. {fig_no}: {text} ({suffix})", fontsize=9)


# ----------------------------------------------------------------------- figures
def fig3(logs: dict[str, SimLog], which: str, out: Path, tol: float) -> str:
    """Cartesian deviation from the straight segment during the transition."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for m in _methods(logs, which):
        t, d = deviation_series(logs[m], tol)
        ax.plot(np.maximum(t, 1e-3), d * 1e3, **style(m))
    ax.set_xscale("log")
    ax.set_xlabel("time since start t [s] (log; t = 0 drawn at 1 ms)")
    ax.set_ylabel("distance from line x(q_home)→x_start [mm]")
    _title(ax, 3, "Cartesian deviation during the transition", which)
    ax.grid(True, alpha=0.3)
    _legend(ax, loc="upper left")
    return save_figure(fig, out, f"fig3_{which}")


def _peak_abs(x: np.ndarray) -> np.ndarray:
    return np.maximum(np.max(np.abs(x), axis=1), FLOOR)


def fig4(logs: dict[str, SimLog], which: str, out: Path, v_max: float, horizon: float) -> str:
    """Peak joint speed ``max_i |q̇_i|`` (commanded) over the start-up."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for m in _methods(logs, which):
        log = logs[m]
        n = min(log.n_steps, round(horizon / log.dt))
        ax.step(log.t[:n], _peak_abs(log.v_cmd[:n]), where="post", **style(m))
    ax.axhline(v_max, color="gray", lw=0.8, ls="--", label=f"v_max = {v_max:g} rad/s")
    ax.set_yscale("log")
    ax.set_ylim(bottom=1e-3)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("max_i |q̇_i| commanded [rad/s] (log)")
    _title(ax, 4, "joint velocity at start-up", which)
    ax.grid(True, alpha=0.3)
    _legend(ax, loc="upper right")
    return save_figure(fig, out, f"fig4_{which}")


def fig5(logs: dict[str, SimLog], which: str, out: Path, a_max: float, horizon: float) -> str:
    """Peak joint acceleration ``max_i |q̈_i|`` (commanded, finite differences)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    names = ("paper", "lm") if which == "paper" else _methods(logs, which)
    for m in [m for m in names if m in logs]:
        log = logs[m]
        n = min(log.n_steps, round(horizon / log.dt))
        ax.step(log.t[:n], _peak_abs(accelerations(log)[:n]), where="post", **style(m))
    ax.axhline(a_max, color="gray", lw=0.8, ls="--", label=f"a_max = {a_max:g} rad/s²")
    ax.set_yscale("log")
    ax.set_ylim(bottom=1e-2)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("max_i |q̈_i| commanded [rad/s²] (log)")
    _title(ax, 5, "joint acceleration at start-up", which)
    ax.grid(True, alpha=0.3)
    _legend(ax, loc="upper right")
    return save_figure(fig, out, f"fig5_{which}")


def fig6(logs: dict[str, SimLog], static: dict[str, Any], which: str, out: Path, tol: float) -> str:
    """Tracking-error convergence on a log scale (static iterations, then tracking)."""
    if which == "paper":
        fig, (a0, a1) = plt.subplots(1, 2, figsize=(9, 4), gridspec_kw={"width_ratios": [1, 2]})
        err = np.asarray(static["si"]["errors_m"]) * 1e3
        a0.semilogy(np.arange(err.size), np.maximum(err, FLOOR), "o-", color="tab:blue")
        a0.axhline(tol * 1e3, color="gray", ls="--", lw=0.8, label="ε = 0.1 mm")
        a0.set_xlabel("static iteration i")
        a0.set_ylabel("‖x_start − x(q_i)‖ [mm] (log)")
        a0.set_title("static cold start (t = 0)", fontsize=9)
        a0.grid(True, alpha=0.3)
        _legend(a0, loc="upper right")
        for m in ("paper", "paper_measurement"):
            if m not in logs:
                continue
            log = logs[m]
            h = log.handover_index
            e = np.linalg.norm(log.error_true[h:], axis=1) * 1e3
            a1.semilogy(log.t[h:] - log.t[h], np.maximum(e, FLOOR), **style(m))
        a1.axvline(0.0, color="k", ls="--", lw=0.8, label="handover (tracking starts)")
        a1.axhline(0.04, color="gray", ls=":", lw=0.8, label="paper's 0.04 mm")
        a1.set_xlabel("time since handover [s]")
        a1.set_ylabel("true error ‖x_d − x(q_act)‖ [mm] (log)")
        a1.grid(True, alpha=0.3)
        _legend(a1, loc="upper right")
        fig.suptitle("Paper Fig. 6: tracking-error convergence (paper's method)", fontsize=10)
    else:
        fig, a1 = plt.subplots(figsize=(8, 4))
        for m in _methods(logs, which):
            log = logs[m]
            e = np.linalg.norm(log.error_true, axis=1) * 1e3
            a1.semilogy(log.t, np.maximum(e, FLOOR), lw=0.8, **style(m))
            a1.axvline(log.handover_time, color=style(m)["color"], ls="--", lw=0.6)
        a1.axhline(tol * 1e3, color="gray", ls=":", lw=0.8, label="0.1 mm")
        a1.set_xlabel("time t [s] (dashed: each method's handover)")
        a1.set_ylabel("true error ‖x_target − x(q_act)‖ [mm] (log)")
        _title(a1, 6, "tracking-error convergence", which)
        a1.grid(True, alpha=0.3)
        _legend(a1, loc="upper right")
    return save_figure(fig, out, f"fig6_{which}")


def fig7(logs: dict[str, SimLog], static: dict[str, Any], which: str, out: Path) -> str:
    """Manipulability during the cold start, with and without the null-space term."""
    panels = 1 if which == "paper" else 2
    fig, axes = plt.subplots(1, panels, figsize=(6 + 6 * (panels - 1), 4.2), squeeze=False)
    ax = axes[0, 0]
    labels = {
        "no_nullspace": ("tab:red", "--", "without null space (k = 0)"),
        "si": ("tab:green", "-", "k = 0.05, SI reading (m³)"),
        "normalised": ("tab:olive", "-", "k = 0.05, normalised (lengths / 135 mm)"),
        "normalised_20": ("tab:olive", ":", "normalised, all 20 iterations (ε → 0)"),
    }
    for key, (c, ls, label) in labels.items():
        w = np.asarray(static[key]["w_m3"]) / L3
        ax.plot(np.arange(w.size), w, marker="o", ms=3, color=c, ls=ls, label=label)
    ax.axhline(0.12, color="gray", ls=":", lw=0.8, label="paper: 0.12 → 0.35")
    ax.axhline(0.35, color="gray", ls=":", lw=0.8)
    ax.set_xlabel("static iteration i")
    ax.set_ylabel("w / L³ (L = 135 mm)")
    ax.set_title("Paper Fig. 7: manipulability in the static cold start", fontsize=9)
    ax.grid(True, alpha=0.3)
    _secondary_w_axis(ax)
    _legend(ax, loc="center right")
    if which != "paper":
        ax = axes[0, 1]
        for m in ("qpik", "qpik_no_nullspace", "paper_motion", "quintic", "ruckig", "mink"):
            if m not in logs:
                continue
            log = logs[m]
            sl = log.phase == Phase.COLD_START
            st = style(m)
            if m == "qpik_no_nullspace":
                st = {"color": "gray", "linestyle": "--", "label": "qpik, null-space gain 0"}
            ax.plot(log.t[sl], log.w[sl] / L3, **st)
        ax.set_xlabel("time t [s] (executed transitions)")
        ax.set_ylabel("w / L³")
        ax.set_title("executed cold starts (with qpik and baselines)", fontsize=9)
        ax.grid(True, alpha=0.3)
        _secondary_w_axis(ax)
        _legend(ax, loc="lower right")
        fig.subplots_adjust(wspace=0.45)
    return save_figure(fig, out, f"fig7_{which}")


def fig8(logs: dict[str, SimLog], which: str, out: Path) -> str:
    """Manipulability during the tracking phase."""
    fig, ax = plt.subplots(figsize=(7, 4))
    names = ("paper",) if which == "paper" else _methods(logs, which)
    for m in [m for m in names if m in logs]:
        log = logs[m]
        sl = log.phase == Phase.TRACKING
        ax.plot(log.t[sl] - log.handover_time, log.w[sl] / L3, lw=1, **style(m))
    ax.axhspan(0.12, 0.45, color="gray", alpha=0.12, label="paper's [0.12, 0.45] (units unstated)")
    ax.set_xlabel("time since handover [s]")
    ax.set_ylabel("w / L³ (L = 135 mm)")
    _title(ax, 8, "manipulability during tracking", which)
    ax.grid(True, alpha=0.3)
    _secondary_w_axis(ax)
    _legend(ax, loc="upper right")
    return save_figure(fig, out, f"fig8_{which}")


def fig9(logs: dict[str, SimLog], which: str, out: Path, a_max: float) -> str:
    """Joint accelerations (all joints) around the handover, per method."""
    names = ["paper"] if which == "paper" else _methods(logs, which)
    names = [m for m in names if m in logs and logs[m].handover_index > 0]
    cols = min(3, len(names))
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, m in zip(axes.flat, names, strict=False):
        log = logs[m]
        h = log.handover_index
        lo, hi = max(0, h - 100), min(log.n_steps, h + 200)
        acc = accelerations(log)[lo:hi]
        t = log.t[lo:hi] - log.handover_time
        for i in range(acc.shape[1]):
            ax.step(t * 1e3, acc[:, i], where="post", lw=0.8, label=f"joint {i + 1}")
        ax.axvline(0.0, color="k", ls="--", lw=0.8)
        ax.axhline(a_max, color="gray", ls=":", lw=0.8)
        ax.axhline(-a_max, color="gray", ls=":", lw=0.8)
        ax.set_yscale("symlog", linthresh=a_max)
        ax.set_title(style(m)["label"], fontsize=8)
        ax.set_xlabel("time since handover [ms]")
        ax.set_ylabel("q̈_i commanded [rad/s²] (symlog)")
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=6, loc="upper right")
    suffix = "paper's method" if which == "paper" else "with qpik and other baselines"
    fig.suptitle(
        f"Paper Fig. 9: acceleration continuity at the handover ({suffix}); "
        f"dotted: ±a_max = {a_max:g} rad/s²",
        fontsize=9,
    )
    fig.tight_layout()
    return save_figure(fig, out, f"fig9_{which}")


def _subset(logs: dict[str, SimLog], which: str) -> dict[str, SimLog]:
    """The logs the ``which`` figures draw (fewer to send to a worker)."""
    if which == "all":
        return logs
    keep = (*PAPER_METHODS, "paper_measurement")
    return {m: log for m, log in logs.items() if m in keep}


# ----------------------------------------------------------------------- key numbers
def key_numbers(logs: dict[str, SimLog], tol: float, robot: Any) -> dict[str, Any]:
    """The numbers the claims need, per method (SI units)."""
    out: dict[str, Any] = {}
    for m, log in logs.items():
        h = log.handover_index
        acc = accelerations(log)
        t_dev, dev = deviation_series(log, tol)
        track = log.phase == Phase.TRACKING
        first = log.v_cmd[0]
        d: dict[str, Any] = {
            "first_step_speed": float(np.max(np.abs(first))),
            "first_step_dq": float(np.max(np.abs(first))) * log.dt,
            "peak_speed_tracking": float(np.max(np.abs(log.v_cmd[h:]))),
            "peak_speed_tracking_first_50ms": float(np.max(np.abs(log.v_cmd[h : h + 50]))),
            "initial_tracking_speed": float(np.max(np.abs(log.v_cmd[h]))),
            "peak_accel_tracking": float(np.max(np.abs(acc[h + 1 :]))),
            "peak_accel_tracking_steady": float(
                np.max(np.abs(acc[h + 1 :][log.t[h + 1 : log.n_steps] >= log.handover_time + 0.5]))
            )
            if log.t[log.n_steps - 1] >= log.handover_time + 0.5
            else None,
            "max_deviation_transition": float(np.max(dev)),
            "transition_end_time": float(t_dev[-1]),
            "w_tracking_min": float(np.min(log.w[track])),
            "w_tracking_max": float(np.max(log.w[track])),
            "w_handover": float(log.w[h]),
            "w_home": float(log.w[0]),
        }
        out[m] = d
    return out


def run(
    out_dir: str | Path,
    quick: bool = False,
    *,
    jobs: int = 1,
    backend: str = "loky",
    methods: tuple[str, ...] = ALL_METHODS,
    **_: Any,
) -> dict[str, Any]:
    """Simulate every method on the figure scenario and draw Figs. 3-9 (module doc)."""
    out = Path(out_dir)
    sc = figure_scenario(quick)
    robot = sc.build_robot()
    tol = sc.metrics.sync_tolerance
    variants: list[Any] = [m for m in methods if not (quick and m in QUICK_SKIP)]
    if not quick:
        ns0 = sc.replace(cold_start={"nullspace_gain": 0.0})
        variants.append(("qpik_no_nullspace", "qpik", ns0))
    variants.append(("paper_measurement", "paper", sc.replace(plant={"estimator": "measurement"})))
    runs = run_methods(sc, variants, jobs=jobs, backend=backend)
    logs = {name: r.log for name, r in runs.items() if r.log is not None}
    skipped = {name: r.skipped for name, r in runs.items() if r.log is None}
    static = static_readings(sc)
    lim = robot.limits
    v_max, a_max = float(np.max(lim.v_max)), float(np.max(lim.a_max))
    horizon = max(log.handover_time for log in logs.values()) + 0.3
    tasks = []
    for which in ("paper", "all"):
        sub = _subset(logs, which)
        tasks += [
            (fig3, (sub, which, out, tol)),
            (fig4, (sub, which, out, v_max, horizon)),
            (fig5, (sub, which, out, a_max, horizon)),
            (fig6, (sub, static, which, out, tol)),
            (fig7, (sub, static, which, out)),
            (fig8, (sub, which, out)),
            (fig9, (sub, which, out, a_max)),
        ]
    figures = parallel(tasks, jobs, backend)
    animation = None
    if "qpik" in logs:  # the arm moving (qpik.viz.animate_log), linked from report.md
        animation = animate_log(logs["qpik"], robot, out / ANIMATION, max_frames=80).name
    metrics = {name: metrics_dict(log, sc) for name, log in logs.items()}
    return {
        "scenario": {
            "tracking_duration_s": sc.tracking.duration,
            "dt_s": sc.controller.dt,
            "gain_per_s": sc.tracking.gain,
            "noise_std_m": sc.plant.noise_std,
            "lag_s": sc.plant.lag,
            "estimator": sc.plant.estimator,
            "v_max_rad_s": v_max,
            "a_max_rad_s2": a_max,
            "trajectory": sc.trajectory.model_dump(),
            "q_home_rad": sc.home(robot).tolist(),
        },
        "methods": metrics,
        "key_numbers": key_numbers(logs, tol, robot),
        "static": static,
        "skipped": skipped,
        "wall_time_per_method_s": {n: r.wall_time for n, r in runs.items()},
        "figures": figures,
        "animation": animation,
    }


if __name__ == "__main__":
    exit_main(run, "paper_figures")
