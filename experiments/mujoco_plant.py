"""The headline comparison on a physics plant: the kinematic plant beside MuJoCo-simulated arms.

The paper simulates kinematics with a first-order lag and names physical validation as future
work. Here the same scenario (the packaged default: paper arm, q_home = 0.5 rad, the ellipse,
σ = 0.5 mm, dt = 1 ms) runs on three plants:

* ``kinematic`` — the paper's §3.1 model, ``T_d q̇ + q = q_cmd`` with ``T_d`` = 5 ms;
* ``mujoco_velocity`` — the arm as rigid aluminium links (:func:`qpik.robots.mjcf.to_mjcf`) in
  MuJoCo with joint velocity servos of time constant 5 ms on the heaviest joint, gravity
  compensated, 4 physics steps per control period (:class:`qpik.sim.plants.MujocoPlant`);
* ``mujoco_position`` (full run only) — the same arm with position servos tracking ``∫v dt``.

Methods: ``qpik`` (QP, bounded motion cold start, tracking), ``paper`` (static DLS cold start,
jump to q*, DLS tracking) and ``lm`` (LM IK each step, commanded directly). A second case,
**saturated**, runs ``qpik`` on a fast ellipse (period 0.7 s) with the cold start timed at the
full limits, so the commands sit on ``v_max`` and ``a_max``; it shows how far the measured joint
motion (MuJoCo's ``qvel`` and its difference at dt) goes beyond the commanded bounds, beside the
bound derived from the servo dynamics (:meth:`qpik.sim.plants.MujocoPlant.measured_bounds`).

Each plant also runs ``qpik`` with the plant's own actuator model (row ``qpik + actuator
model``: ``cold_start.actuator_lag = "plant"``, :mod:`qpik.motion.actuator`), so the executed
line deviation, the actual samples over the limits and the sync read model off beside model on;
the saturated case runs with the model too (``saturated_model``; the model compensates the
tracking after the handover as it does the move).

Metrics are those of :mod:`qpik.sim.metrics` (the "actual" velocity is the forward difference of
the actual joint position at dt on every plant), plus the measured ``qvel`` on MuJoCo.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from qpik.errors import MissingDependencyError
from qpik.sim.scenario import Scenario

from .common import (
    default_scenario,
    exit_main,
    fmt,
    markdown_table,
    metrics_dict,
    parallel,
    save_figure,
    style,
)

METHODS = ("qpik", "paper", "lm")
#: plant name -> [plant] table
PLANTS: dict[str, dict[str, Any]] = {
    "kinematic": {"kind": "kinematic"},
    "mujoco_velocity": {"kind": "mujoco", "actuator": "velocity"},
    "mujoco_position": {"kind": "mujoco", "actuator": "position"},
}
QUICK_PLANTS = ("kinematic", "mujoco_velocity")
#: the row of ``qpik`` with ``cold_start.actuator_lag = "plant"`` (qpik.motion.actuator)
LAG_ROW = "qpik + actuator model"
#: the saturated case: fast ellipse, cold start at the full limits
SATURATED = {
    "trajectory": {"period": 0.7},
    "tracking": {"duration": 1.0, "ramp_time": 0.1},
    "cold_start": {"speed_fraction": 1.0},
}


def _case(scenario: Scenario, method: str, bounds: bool) -> dict[str, Any]:
    """One run: its log, the measured ``qvel`` (MuJoCo), and the derived bounds if asked."""
    from baselines import METHODS
    from qpik.sim.recorded import simulate_recorded
    from qpik.sim.simulate import OWN_METHODS

    try:
        log, rec = simulate_recorded(scenario, method, methods={**OWN_METHODS, **METHODS})
    except MissingDependencyError as exc:
        return {"skipped": str(exc)}
    out: dict[str, Any] = {"log": log, "metrics": metrics_dict(log, scenario)}
    out["bound_limited_steps"] = int(np.count_nonzero(log.status == "bound_limited"))
    if scenario.plant.kind == "mujoco":
        qvel = rec.samples_qvel
        out["qvel"] = qvel
        out["peak_qvel"] = np.max(np.abs(qvel), axis=0)
        out["peak_qvel_diff"] = np.max(np.abs(rec.qvel_differences()), axis=0)
        out["servo"] = rec.plant.describe()
        if bounds:
            lim = scenario.build_robot().limits
            vb, ab = rec.plant.measured_bounds(lim, rec.samples_q, qvel)
            out["bound_qvel"], out["bound_qvel_diff"] = vb, ab
    return out


def run(
    out_dir: str | Path, quick: bool = False, *, jobs: int = 1, backend: str = "loky", **_: Any
) -> dict[str, Any]:
    """Headline comparison on the kinematic and the MuJoCo plants (module doc)."""
    out = Path(out_dir)
    base = default_scenario(quick)
    plants = QUICK_PLANTS if quick else tuple(PLANTS)
    keys, tasks = [], []
    for plant in plants:
        for method in METHODS:
            keys.append(("headline", plant, method))
            tasks.append((_case, (base.replace(plant=PLANTS[plant]), method, False)))
        keys.append(("headline", plant, LAG_ROW))  # qpik with the plant's actuator model
        lagged = base.replace(plant=PLANTS[plant], cold_start={"actuator_lag": "plant"})
        tasks.append((_case, (lagged, "qpik", False)))
        keys.append(("saturated", plant, "qpik"))
        sat = base.replace(plant=PLANTS[plant], **SATURATED)
        tasks.append((_case, (sat, "qpik", True)))
        keys.append(("saturated", plant, LAG_ROW))  # the same with the plant's actuator model
        tasks.append((_case, (sat.replace(cold_start={"actuator_lag": "plant"}), "qpik", False)))
    results = dict(zip(keys, parallel(tasks, jobs, backend), strict=True))
    limits = base.build_robot().limits
    rows = (*METHODS, LAG_ROW)
    headline = {p: {m: _numbers(results[("headline", p, m)]) for m in rows} for p in plants}
    saturated = {p: _numbers(results[("saturated", p, "qpik")]) for p in plants}
    saturated_model = {p: _numbers(results[("saturated", p, LAG_ROW)]) for p in plants}
    figures = [
        _error_figure(results, plants, out),
        _saturation_figure(results, plants, limits, out),
    ]
    summary = _summary(headline, saturated, float(limits.v_max[0]), float(limits.a_max[0]))
    summary += _model_summary(saturated, saturated_model)
    return {
        "scenario": "packaged default (qpik/data/default.toml)"
        + (", tracking 1 s (quick)" if quick else ""),
        "plants": {p: PLANTS[p] for p in plants},
        "methods": list(METHODS),
        "saturated_case": SATURATED,
        "limits": {"v_max": limits.v_max, "a_max": limits.a_max},
        "headline": headline,
        "saturated": saturated,
        "saturated_model": saturated_model,
        "servo": {p: results[("headline", p, "qpik")].get("servo") for p in plants},
        "markdown": table_markdown(headline, saturated),
        "explanation": _explanation(
            headline, saturated, results, plants, float(limits.v_max[0]), float(limits.a_max[0])
        ),
        "figures": figures,
        "summary": summary,
    }


def _model_summary(off: dict[str, Any], on: dict[str, Any]) -> list[str]:
    """The saturated case with the actuator model off and on: actual samples over the limits
    (move and tracking), tracking RMS."""
    lines = []
    for plant in off:
        a, b = off[plant], on[plant]
        if "skipped" in a or "skipped" in b:
            continue
        jerk = [x["over_limits"].get("jerk_actual") for x in (a, b)]
        lines.append(
            f"{plant} saturated, actuator model off/on: actual v+a samples over "
            f"{a['over_va_actual']}/{b['over_va_actual']}, jerk {jerk[0]}/{jerk[1]}; "
            f"tracking RMS {fmt(a['tracking_rms_true'] * 1e3, 3)}/"
            f"{fmt(b['tracking_rms_true'] * 1e3, 3)} mm; sync {fmt(a['sync_time'], 3)}/"
            f"{fmt(b['sync_time'], 3)} s"
        )
    return lines


def _numbers(case: dict[str, Any]) -> dict[str, Any]:
    """The JSON-ready numbers of one case."""
    if "skipped" in case:
        return {"skipped": case["skipped"]}
    m = case["metrics"]
    keys = (
        "sync_time",
        "max_path_deviation",
        "tracking_rms_true",
        "tracking_max_true",
        "peak_speed_cmd",
        "peak_speed_act",
        "peak_accel_cmd",
        "peak_accel_act",
        "total_over_limits",
        "over_limits",
        "w_min_tracking",
        "step_time_median",
    )
    d = {k: m.get(k) for k in keys}
    d["cold_start_status"] = m["info"].get("cold_start_status")
    d["bound_limited_steps"] = case["bound_limited_steps"]
    counts = m["over_limits"]
    for src in ("commanded", "actual"):
        d[f"over_va_{src}"] = counts[f"velocity_{src}"] + counts[f"acceleration_{src}"]
    for k in ("peak_qvel", "peak_qvel_diff", "bound_qvel", "bound_qvel_diff"):
        if k in case:
            d[k] = case[k].tolist()
    return d


def table_markdown(headline: dict[str, Any], saturated: dict[str, Any]) -> str:
    """Two tables: every (plant, method) on the default scenario; qpik saturated per plant."""
    header = [
        "plant",
        "method",
        "cold start",
        "sync time [s]",
        "path dev. [mm]",
        "track RMS / max true [mm]",
        "peak |q̇| cmd / act [rad/s]",
        "peak |q̈| cmd / act [rad/s²]",
        "peak qvel [rad/s]",
        "samples over v, a limits cmd / act",
    ]
    rows = []
    for plant, entry in headline.items():
        for method, d in entry.items():
            if "skipped" in d:
                rows.append([plant, method, d["skipped"], *["-"] * 7])
                continue
            rows.append(
                [
                    plant,
                    method,
                    d["cold_start_status"] or "-",
                    fmt(d["sync_time"]),
                    fmt(d["max_path_deviation"], scale=1e3),
                    f"{fmt(d['tracking_rms_true'], scale=1e3)} / "
                    f"{fmt(d['tracking_max_true'], scale=1e3)}",
                    f"{fmt(d['peak_speed_cmd'])} / {fmt(d['peak_speed_act'])}",
                    f"{fmt(d['peak_accel_cmd'])} / {fmt(d['peak_accel_act'])}",
                    fmt(max(d["peak_qvel"])) if "peak_qvel" in d else "-",
                    f"{d['over_va_commanded']} / {d['over_va_actual']}",
                ]
            )
    sat_header = [
        "plant (qpik, saturated)",
        "bound-limited steps",
        "peak |q̇| cmd / Δq/dt / qvel [rad/s]",
        "peak |q̈| cmd / Δ²q/dt² / Δqvel/dt [rad/s²]",
        "derived bound qvel / Δqvel/dt",
        "samples over v, a limits cmd / act",
    ]
    sat_rows = []
    for plant, d in saturated.items():
        if "skipped" in d:
            sat_rows.append([plant, d["skipped"], *["-"] * 4])
            continue
        meas = "peak_qvel" in d
        sat_rows.append(
            [
                plant,
                str(d["bound_limited_steps"]),
                f"{fmt(d['peak_speed_cmd'], 4)} / {fmt(d['peak_speed_act'], 4)} / "
                + (fmt(max(d["peak_qvel"]), 4) if meas else "-"),
                f"{fmt(d['peak_accel_cmd'], 4)} / {fmt(d['peak_accel_act'], 4)} / "
                + (fmt(max(d["peak_qvel_diff"]), 4) if meas else "-"),
                f"{fmt(max(d['bound_qvel']))} / {fmt(max(d['bound_qvel_diff']))}"
                if meas
                else "= limits (convex lag)",
                f"{d['over_va_commanded']} / {d['over_va_actual']}",
            ]
        )
    return markdown_table(header, rows) + "\n\n" + markdown_table(sat_header, sat_rows)


def _summary(
    headline: dict[str, Any], saturated: dict[str, Any], v_max: float, a_max: float
) -> list[str]:
    lines = []
    for plant, entry in headline.items():
        q = entry["qpik"]
        if "skipped" in q:
            lines.append(f"{plant}: {q['skipped']}")
            continue
        lines.append(
            f"{plant}: qpik cold start {q['cold_start_status']}, sync {fmt(q['sync_time'])} s, "
            f"tracking RMS {fmt(q['tracking_rms_true'], scale=1e3)} mm, "
            f"path deviation {fmt(q['max_path_deviation'], scale=1e3)} mm, "
            f"over limits {q['total_over_limits']}"
        )
    for plant, s in saturated.items():
        if "peak_qvel" not in s:
            continue
        pv, pa = max(s["peak_qvel"]), max(s["peak_qvel_diff"])
        lines.append(
            f"{plant} saturated: measured |qvel| {fmt(pv, 4)} rad/s "
            f"({fmt(100 * (pv / v_max - 1), 2)} % over v_max), Δqvel/dt {fmt(pa, 4)} rad/s² "
            f"({fmt(100 * (pa / a_max - 1), 2)} % over a_max); derived bounds "
            f"{fmt(max(s['bound_qvel']), 3)} rad/s, {fmt(max(s['bound_qvel_diff']), 3)} rad/s²"
        )
    return lines


def _get(table: dict[str, Any], plant: str, method: str | None, key: str) -> Any:
    entry = table.get(plant, {})
    entry = entry.get(method, {}) if method is not None else entry
    return entry.get(key)


def _sync(t: float | None) -> str:
    return "never within the run" if t is None else f"after {fmt(t)} s"


def _explanation(
    headline: dict[str, Any],
    saturated: dict[str, Any],
    results: dict[tuple[str, str, str], Any],
    plants: tuple[str, ...],
    v_max: float,
    a_max: float,
) -> list[str]:
    """Why the plants differ, with this run's numbers (shown in the report); ``v_max`` [rad/s]
    and ``a_max`` [rad/s²] are the (uniform) limits of the arm."""
    h, s = headline, saturated
    mm = 1e3
    out = []
    if "mujoco_velocity" in plants:
        tau = (results[("headline", "mujoco_velocity", "qpik")].get("servo") or {}).get(
            "servo_time_constant_qpos0", []
        )
        out.append(
            "Velocity servos: qpik tracks with "
            f"{fmt(_get(h, 'mujoco_velocity', 'qpik', 'tracking_rms_true'), scale=mm)} mm RMS "
            f"against {fmt(_get(h, 'kinematic', 'qpik', 'tracking_rms_true'), scale=mm)} mm on "
            "the kinematic plant, and its cold start leaves the line by "
            f"{fmt(_get(h, 'mujoco_velocity', 'qpik', 'max_path_deviation'), scale=mm)} mm "
            f"against {fmt(_get(h, 'kinematic', 'qpik', 'max_path_deviation'), scale=mm)} mm. "
            "The estimator's model lags every joint by T_d = 5 ms, but with one servo gain the "
            "lighter joints are faster (time constants at q = 0: "
            + ", ".join(f"{1e3 * t:.2g}" for t in tau)
            + " ms) and the links push each other; the bias filter (τ_b = 0.5 s) absorbs that "
            "model error only slowly. The commanded motion is the same ("
            f"{_get(h, 'mujoco_velocity', 'qpik', 'over_va_commanded')} commanded samples over "
            "a velocity or acceleration limit)."
        )
        out.append(
            "The paper and LM jump to the IK solution in one step (commands up to "
            f"{fmt(_get(h, 'mujoco_velocity', 'paper', 'peak_speed_cmd'))} rad/s). On MuJoCo "
            "the arm really whips: measured qvel up to "
            f"{fmt(max(_get(h, 'mujoco_velocity', 'paper', 'peak_qvel') or [0]))} rad/s with "
            "velocity servos. A velocity servo has no position feedback, so the velocity errors "
            "of that transient stay as joint offsets that only the slow bias filter removes: the "
            f"paper synchronises {_sync(_get(h, 'mujoco_velocity', 'paper', 'sync_time'))} "
            f"(kinematic plant: {_sync(_get(h, 'kinematic', 'paper', 'sync_time'))}), LM "
            f"{_sync(_get(h, 'mujoco_velocity', 'lm', 'sync_time'))} "
            f"(kinematic plant: {_sync(_get(h, 'kinematic', 'lm', 'sync_time'))})."
        )
    if "mujoco_position" in plants:
        out.append(
            "Position servos (ramp lag k_v/k_p = T_d, the estimator's model): qpik tracks with "
            f"{fmt(_get(h, 'mujoco_position', 'qpik', 'tracking_rms_true'), scale=mm)} mm RMS, "
            "as on the kinematic plant; the jump methods recover quickly too (the servo pulls "
            "the arm to the commanded position), after a whip of "
            f"{fmt(max(_get(h, 'mujoco_position', 'paper', 'peak_qvel') or [0]))} rad/s."
        )
    for plant in ("mujoco_velocity", "mujoco_position"):
        d = s.get(plant, {})
        if "peak_qvel" not in d:
            continue
        out.append(
            f"Commands on their bounds ({plant}): the commanded motion stays inside v_max and "
            "a_max, the measured one goes beyond them by "
            f"{fmt(100 * (max(d['peak_qvel']) / v_max - 1.0), 2)} % (qvel) and "
            f"{fmt(100 * (max(d['peak_qvel_diff']) / a_max - 1.0), 2)} % (Δqvel/dt): the links' "
            "inertial coupling, which the kinematic plant (a convex average of the commands, "
            "exactly inside) does not have. The bound derived from the servo dynamics "
            f"({fmt(max(d['bound_qvel']))} rad/s, {fmt(max(d['bound_qvel_diff']))} rad/s²; "
            "qpik.sim.plants.MujocoPlant.measured_bounds) holds; it is loose because it assumes "
            "the worst signs on every coupled joint at once."
        )
    return out


# --------------------------------------------------------------------------- figures
def _error_figure(results: dict[tuple[str, str, str], Any], plants: tuple[str, ...], out: Path):  # type: ignore[no-untyped-def]
    fig, axes = plt.subplots(1, len(plants), figsize=(4.2 * len(plants), 3.4), sharey=True)
    for ax, plant in zip(np.atleast_1d(axes), plants, strict=True):
        for method in METHODS:
            case = results[("headline", plant, method)]
            if "log" not in case:
                continue
            log = case["log"]
            err = np.linalg.norm(log.error_true, axis=1) * 1e3
            ax.semilogy(log.t, np.maximum(err, 1e-4), lw=0.9, **style(method))
        ax.axhline(0.1, color="gray", lw=0.6, ls=":", label="0.1 mm")
        ax.set_title(plant, fontsize=9)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("true end-effector error ‖x_target − x‖ [mm]")
    np.atleast_1d(axes)[-1].legend(fontsize=6, loc="upper right")
    fig.suptitle("Default scenario on each plant: cold start, then tracking", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out, "mujoco_plant_error")


def _saturation_figure(  # type: ignore[no-untyped-def]
    results: dict[tuple[str, str, str], Any], plants: tuple[str, ...], limits: Any, out: Path
):
    fig, axes = plt.subplots(2, len(plants), figsize=(4.2 * len(plants), 5.6), sharex=True)
    axes = np.asarray(axes).reshape(2, len(plants))
    for col, plant in enumerate(plants):
        case = results[("saturated", plant, "qpik")]
        if "log" not in case:
            continue
        log = case["log"]
        t = log.t[:-1]
        v_cmd = np.max(np.abs(log.v_cmd), axis=1)
        a_cmd = np.max(np.abs(np.diff(log.v_cmd, axis=0, prepend=0.0)), axis=1) / log.dt
        if "qvel" in case:
            v_meas = np.max(np.abs(case["qvel"][1:]), axis=1)
            a_meas = np.max(np.abs(np.diff(case["qvel"], axis=0)), axis=1) / log.dt
            label = "measured (MuJoCo qvel)"
        else:
            v_act = log.v_act()
            v_meas = np.max(np.abs(v_act), axis=1)
            a_meas = np.max(np.abs(np.diff(v_act, axis=0, prepend=0.0)), axis=1) / log.dt
            label = "actual (Δq/dt)"
        for row, (cmd, meas, lim, unit) in enumerate(
            (
                (v_cmd, v_meas, limits.v_max[0], "max_i |q̇_i| [rad/s]"),
                (a_cmd, a_meas, limits.a_max[0], "max_i |q̈_i| (Δ at dt) [rad/s²]"),
            )
        ):
            ax = axes[row, col]
            ax.plot(t, meas, color="tab:red", lw=0.8, label=label)
            ax.plot(t, cmd, color="black", lw=0.8, ls="--", label="commanded")
            ax.axhline(lim, color="gray", lw=0.8, ls=":", label="limit")
            ax.set_ylabel(unit, fontsize=8)
            ax.grid(True, alpha=0.3)
        axes[0, col].set_title(f"{plant} (qpik, saturated case)", fontsize=9)
        axes[1, col].set_xlabel("t [s]")
    axes[0, -1].legend(fontsize=6, loc="lower right")
    fig.suptitle("Commands on their bounds: commanded vs measured joint motion", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out, "mujoco_plant_saturation")


if __name__ == "__main__":
    exit_main(run, "mujoco_plant")
