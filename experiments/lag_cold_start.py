"""The cold start on plants with dynamics: the line as executed, the actual limits, model off/on.

Every row runs the ``qpik`` method twice in the same process, with the actuator model off
(``cold_start.actuator_lag`` unset: the command is taken for the motion) and on
(``actuator_lag = "plant"``: :mod:`qpik.motion.actuator`, the plant's own lag; the fusion
estimator then predicts with it too). Measured on the *executed* plant by
:mod:`qpik.sim.metrics`: the largest distance of the actual end effector from the segment up to
its arrival (``max_path_deviation``), the (sample, joint) pairs whose actual velocity,
acceleration or jerk (finite differences of the actual joint positions at dt, from rest) is over
its limit, and the synchronisation time (the error stays below 0.1 mm from then to the end).

Rows:

* ``paper plant``: the default scenario on the paper's kinematic plant (first-order lag
  ``T_d`` = 5 ms, :mod:`qpik.sim.plant`), noise off, from the default home and from 20 homes
  uniform in ``[−π/2, π/2]⁵`` (:func:`experiments.timing_vs_toppra.homes`, its seed); sync
  over toppra's duration on the line's joint path (velocity and acceleration limits,
  :func:`experiments.timing_vs_toppra.toppra_timing`). Homes whose line is infeasible (the
  cold start then moves in joint space) are counted and left out.
* ``paper plant, noise``: the default scenario as shipped (σ = 0.5 mm): tracking RMS.
* ``mujoco``: the shipped ``qpik:mujoco.toml`` (velocity servos, σ = 0.5 mm), and noise off;
  sync over the same arm's on the ideal plant (``lag = 0``, noise off, model off).
* ``example arm``: the shipped MJCF arm ``qpik:example_arm.toml`` (its own velocity servos,
  gains and force ranges as written), noise as shipped and off.

``python -m experiments.lag_cold_start --out DIR [--quick] [--jobs N]`` (quick: the default
homes only, 0.3 s of tracking).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from qpik.motion.line import line_joint_path
from qpik.robots import paper_arm
from qpik.sim.scenario import Scenario, load_scenario
from qpik.sim.simulate import simulate

from .common import exit_main, fmt, markdown_table, metrics_dict, parallel
from .timing_vs_toppra import N_HOMES, SEED, homes, toppra_timing

TRACKING = 0.5  # [s] of tracking after the handover on the paper plant (the sync holds to the end)
#: [s] of tracking of the shipped scenarios: the MuJoCo runs without the model synchronise late
NAMED_TRACKING = 1.5
MODELS = {"off": None, "on": "plant"}


def _shipped(name: str) -> Scenario:
    from qpik._resources import data_dir

    return Scenario.from_toml(data_dir() / name)


def one_run(scenario: Scenario, lag: str | None) -> dict[str, Any]:
    """The numbers of one run with the actuator model ``lag`` (None: off)."""
    sc = scenario.replace(cold_start={"actuator_lag": lag, "reference_lag": None})
    if lag is not None and scenario.cold_start.reference_lag is not None:
        sc = sc.replace(cold_start={"reference_lag": scenario.cold_start.reference_lag})
    m = metrics_dict(simulate(sc), sc)
    over = m["over_limits"]
    return {
        "status": m["info"].get("cold_start_status"),
        "planned_s": m["info"].get("segment_duration"),
        "sync_s": m["sync_time"],
        "deviation_m": m["max_path_deviation"],
        "over_actual": [over[f"{q}_actual"] for q in ("velocity", "acceleration", "jerk")],
        "over_commanded": [over[f"{q}_commanded"] for q in ("velocity", "acceleration", "jerk")],
        "tracking_rms_m": m["tracking_rms_true"],
    }


def paper_home(q_home: list[float], tracking: float) -> dict[str, Any]:
    """One home on the paper plant, noise off: both runs and toppra's duration."""
    sc = load_scenario().replace(
        plant={"noise_std": 0.0},
        cold_start={"q_home": q_home},
        tracking={"duration": tracking},
    )
    robot = paper_arm()
    line = line_joint_path(robot, np.array(q_home), np.array(sc.trajectory.start))
    row: dict[str, Any] = {"q_home": q_home, "feasible": line.feasible}
    if not line.feasible:
        return row
    row["toppra_s"] = toppra_timing(line.spline(), robot)[0]
    for key, lag in MODELS.items():
        row[key] = one_run(sc, lag)
    return row


def scenario_rows(name: str, scenario: Scenario) -> dict[str, Any]:
    """A shipped scenario: both runs, and the ideal plant's sync (same arm, lag 0, noise off)."""
    ideal = scenario.replace(
        plant={"kind": "kinematic", "lag": 0.0, "noise_std": 0.0},
        cold_start={"actuator_lag": None, "reference_lag": None},
    )
    out: dict[str, Any] = {key: one_run(scenario, lag) for key, lag in MODELS.items()}
    out["ideal_sync_s"] = metrics_dict(simulate(ideal), ideal)["sync_time"]
    out["name"] = name
    return out


def _named(quick: bool) -> dict[str, Scenario]:
    track = {"duration": 1.0 if quick else NAMED_TRACKING}
    mujoco, example = _shipped("mujoco.toml"), _shipped("example_arm.toml")
    return {
        "paper plant, noise (default.toml)": load_scenario().replace(
            tracking={"duration": 1.0 if quick else 3.0}
        ),
        "mujoco (mujoco.toml)": mujoco.replace(tracking=track),
        "mujoco, noise off": mujoco.replace(tracking=track, plant={"noise_std": 0.0}),
        "example arm (example_arm.toml)": example.replace(tracking=track),
        "example arm, noise off": example.replace(tracking=track, plant={"noise_std": 0.0}),
    }


def _paper_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r["feasible"]]
    out: dict[str, Any] = {"homes": len(rows), "feasible": len(ok)}
    for key in MODELS:
        ratio = np.array([np.nan if r[key]["sync_s"] is None else r[key]["sync_s"] for r in ok])
        ratio = ratio / np.array([r["toppra_s"] for r in ok])
        out[key] = {
            "deviation_max_m": max(r[key]["deviation_m"] for r in ok),
            "deviation_default_m": ok[0][key]["deviation_m"] if rows[0]["feasible"] else None,
            "over_actual": np.sum([r[key]["over_actual"] for r in ok], axis=0).tolist(),
            "over_commanded": np.sum([r[key]["over_commanded"] for r in ok], axis=0).tolist(),
            "sync_over_toppra_median": float(np.nanmedian(ratio)),
            "sync_over_toppra_max": float(np.max(ratio)),  # nan if a home never synchronises
            "converged": sum(r[key]["status"] == "converged" for r in ok),
        }
    return out


def table_markdown(paper: dict[str, Any], named: dict[str, dict[str, Any]]) -> str:
    """One row per (plant, model): deviation, actual samples over v/a/j, sync."""
    header = [
        "plant",
        "model",
        "max executed deviation [mm]",
        "actual samples over v / a / j",
        "commanded over v / a / j",
        "sync [s] (ratio)",
        "tracking RMS [mm]",
    ]
    rows = []
    for key in MODELS:
        p = paper[key]
        rows.append(
            [
                f"paper plant, noise off, {paper['feasible']} homes",
                key,
                f"{fmt(p['deviation_max_m'], 4, 1e3)} (default home "
                f"{fmt(p['deviation_default_m'], 4, 1e3)})",
                " / ".join(map(str, p["over_actual"])),
                " / ".join(map(str, p["over_commanded"])),
                f"{fmt(p['sync_over_toppra_median'])} (median) / "
                f"{fmt(p['sync_over_toppra_max'])} (max) x toppra",
                "-",
            ]
        )
    for name, entry in named.items():
        for key in MODELS:
            d = entry[key]
            ideal = entry["ideal_sync_s"]
            ratio = None if d["sync_s"] is None or not ideal else d["sync_s"] / ideal
            rows.append(
                [
                    name,
                    key,
                    fmt(d["deviation_m"], 4, 1e3),
                    " / ".join(map(str, d["over_actual"])),
                    " / ".join(map(str, d["over_commanded"])),
                    f"{fmt(d['sync_s'])} ({fmt(ratio)} x ideal plant)",
                    fmt(d["tracking_rms_m"], 4, 1e3),
                ]
            )
    return markdown_table(header, rows)


def run(
    out_dir: str | Path, quick: bool = False, *, jobs: int = 1, backend: str = "loky", **_: Any
) -> dict[str, Any]:
    """Every row of the module doc; one task per home and per shipped scenario."""
    rng = np.random.default_rng(SEED)
    qs = homes(paper_arm(), 0 if quick else N_HOMES, rng)
    tracking = 0.3 if quick else TRACKING
    named = _named(quick)
    tasks: list[tuple[Any, tuple[Any, ...]]] = [(paper_home, (q.tolist(), tracking)) for q in qs]
    tasks += [(scenario_rows, (name, sc)) for name, sc in named.items()]
    done = parallel(tasks, jobs, backend)
    paper_rows, named_rows = done[: len(qs)], done[len(qs) :]
    paper = _paper_summary(paper_rows)
    by_name = {r["name"]: r for r in named_rows}
    markdown = table_markdown(paper, by_name)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    (Path(out_dir) / "lag_cold_start.md").write_text(markdown + "\n")
    return {
        "paper_plant": paper,
        "paper_homes": paper_rows,
        "scenarios": by_name,
        "markdown": markdown,
        "summary": markdown.splitlines(),
        "figures": [],
    }


if __name__ == "__main__":
    exit_main(run, "lag_cold_start")
