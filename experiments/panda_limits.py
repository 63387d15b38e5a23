"""Every commanded and actual sample against the Franka Panda's published limits, at 1 kHz.

The Panda (modified DH, :func:`qpik.robots.panda`) with Franka's published joint limits:
position, velocity (2.175–2.61 rad/s), acceleration (7.5–20 rad/s²) and jerk
(3750–10000 rad/s³). Each run is checked with :func:`qpik.check_limits`, which reports every
sample ``(k, joint)`` over a limit, commanded and actual (the plant's 5 ms lag), with finite
differences at ``dt = 1 ms`` and the arm at rest before ``t = 0``.

Cases (the packaged default scenario with ``[robot] name = "panda"``, ``use_jerk = true`` and
the Panda's "ready" pose as ``q_home``; σ = 0.5 mm sensor noise, seed 0):

* ``default`` — the default trajectory unchanged (the paper's 20 × 10 mm ellipse from
  (70, 30, 60) mm, close to the Panda's base: a long, folded cold start);
* ``workspace`` — the ellipse moved into the Panda's usual workspace: start (0.45, 0.10, 0.45) m,
  semi-axes 0.10 × 0.05 m (:data:`WORKSPACE_TRAJECTORY`);
* ``mc_<i>`` — Monte Carlo: ``q_home`` uniform in the joint range shrunk by 0.2 rad per side,
  from ``np.random.default_rng(SEED)``, on the workspace trajectory, noise seed ``i``.

Every method runs on every case: qpik's QP controller and the baselines, under the same
checker. The claim checked: **zero violations for qpik**; the baselines' counts are reported,
not asserted. ``python -m experiments.panda_limits [--quick] [--jobs N] --out DIR``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from qpik.robots import panda
from qpik.robots.library import PANDA_A_MAX, PANDA_J_MAX, PANDA_Q_MAX, PANDA_Q_MIN, PANDA_V_MAX
from qpik.sim.metrics import check_limits
from qpik.sim.scenario import Scenario, load_scenario

from .common import exit_main, markdown_table, parallel, simulate_one, write_json

#: Franka's "ready" pose [rad]
READY = (0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4)
#: the ellipse in the Panda's usual workspace [m]
WORKSPACE_TRAJECTORY = {"start": [0.45, 0.10, 0.45], "semi_axes": [0.10, 0.05]}
METHODS = ("qpik", "paper", "paper_motion", "lm", "lm_loop", "quintic", "ruckig", "mink")
QUICK_METHODS = ("qpik", "lm", "quintic")
N_MC, N_MC_QUICK = 6, 3  # full mode sized for the 5-minute `qpik reproduce` budget
MC_MARGIN = 0.2  # [rad] kept from each position limit when drawing q_home
SEED = 2024


def published_limits() -> dict[str, list[float]]:
    """The Panda's published limits as a ``[robot.limits]`` table (SI units)."""
    return {
        "q_min": list(PANDA_Q_MIN),  # [rad]
        "q_max": list(PANDA_Q_MAX),  # [rad]
        "v_max": list(PANDA_V_MAX),  # [rad/s]
        "a_max": list(PANDA_A_MAX),  # [rad/s²]
        "j_max": list(PANDA_J_MAX),  # [rad/s³]
    }


def panda_scenario(**tables: Any) -> Scenario:
    """The default scenario on the Panda (published limits, jerk bound on, ready pose), with
    ``tables`` merged in (:meth:`~qpik.sim.scenario.Scenario.replace`).

    The limits are given explicitly: ``replace`` merges tables, so ``robot = {"name":
    "panda"}`` alone would keep the default scenario's ``[robot.limits]`` (the paper arm's).
    """
    base = {
        "robot": {"name": "panda", "limits": published_limits()},
        "controller": {"use_jerk": True},
        "cold_start": {"q_home": list(READY)},
    }
    for key, value in tables.items():
        base[key] = {**base.get(key, {}), **value} if isinstance(value, dict) else value
    return load_scenario().replace(**base)


def monte_carlo_homes(n: int, seed: int = SEED, margin: float = MC_MARGIN) -> list[list[float]]:
    """``n`` home poses [rad], uniform in ``[q_min + margin, q_max − margin]`` per joint."""
    lim = panda().limits
    rng = np.random.default_rng(seed)
    return [rng.uniform(lim.q_min + margin, lim.q_max - margin).tolist() for _ in range(n)]


def cases(quick: bool) -> dict[str, Scenario]:
    """The scenarios of the module doc (quick: 1 s of tracking, no ``default`` case)."""
    track = {"duration": 1.0} if quick else {}
    out = {}
    if not quick:
        out["default"] = panda_scenario()
    out["workspace"] = panda_scenario(trajectory=WORKSPACE_TRAJECTORY, tracking=track)
    for i, home in enumerate(monte_carlo_homes(N_MC_QUICK if quick else N_MC)):
        out[f"mc_{i}"] = panda_scenario(
            trajectory=WORKSPACE_TRAJECTORY, cold_start={"q_home": home}, tracking=track, seed=i
        )
    return out


def check_one(scenario: Scenario, method: str, case: str) -> dict[str, Any]:
    """Simulate ``method`` on ``scenario`` and return its :func:`check_limits` report."""
    run = simulate_one(scenario, method)
    if run.log is None:
        return {"case": case, "method": method, "skipped": run.skipped}
    report = check_limits(run.log, panda())
    return {
        "case": case,
        "method": method,
        "steps": run.log.n_steps,
        "violations": report.total,
        "counts": report.counts,
        "peaks": report.peaks,
        "cold_start_status": run.log.info.get("cold_start_status"),
        "statuses": sorted(set(run.log.status.tolist())),
        "wall_time_s": run.wall_time,
    }


def run(
    out_dir: str | Path, quick: bool = False, *, jobs: int = 1, backend: str = "loky", **_: Any
) -> dict[str, Any]:
    """Check every method on every case against the Panda's published limits (module doc)."""
    methods = QUICK_METHODS if quick else METHODS
    scenarios = cases(quick)
    tasks = [(check_one, (sc, m, name)) for name, sc in scenarios.items() for m in methods]
    rows = parallel(tasks, jobs, backend)
    per_method: dict[str, dict[str, Any]] = {}
    for m in methods:
        mine = [r for r in rows if r["method"] == m and "skipped" not in r]
        keys = sorted({k for r in mine for k in r["counts"]})
        per_method[m] = {
            "runs": len(mine),
            "skipped": [r["skipped"] for r in rows if r["method"] == m and "skipped" in r],
            "runs_with_violations": sum(r["violations"] > 0 for r in mine),
            "violations": sum(r["violations"] for r in mine),
            "counts": {k: sum(r["counts"].get(k, 0) for r in mine) for k in keys},
            "steps": sum(r["steps"] for r in mine),
        }
    qp = per_method["qpik"]
    table = markdown_table(
        ["method", "runs", "runs with violations", "samples over limits", "by quantity"],
        [
            [
                m,
                s["runs"],
                s["runs_with_violations"],
                s["violations"],
                ", ".join(f"{k}={v}" for k, v in s["counts"].items() if v) or "-",
            ]
            for m, s in per_method.items()
        ],
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "panda_limits.md").write_text(table + "\n")
    result = {
        "robot": "panda (published limits: position, velocity, acceleration, jerk)",
        "dt_s": 1e-3,
        "cases": list(scenarios),
        "methods": list(methods),
        "per_method": per_method,
        "runs": rows,
        "claim_zero_violations_qpik": qp["violations"] == 0,
        "figures": [],
        "summary": [
            f"qpik: {qp['violations']} samples over a limit in {qp['runs']} runs "
            f"({qp['steps']} steps) — claim 'zero violations' "
            + ("holds" if qp["violations"] == 0 else "FAILS"),
            *[
                f"{m}: {s['violations']} samples over limits in {s['runs_with_violations']}/"
                f"{s['runs']} runs" + (f" (skipped {len(s['skipped'])})" if s["skipped"] else "")
                for m, s in per_method.items()
                if m != "qpik"
            ],
        ],
    }
    write_json(out / "panda_limits.json", result)
    return result


if __name__ == "__main__":
    exit_main(run, "panda_limits")
