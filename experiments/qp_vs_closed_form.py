"""The damped task-priority QP against the closed-form DLS step (docs/design.md §3-§5).

Four measurements on the paper arm:

1. **Equivalence with no bound active** — random states (``q`` uniform in ``[-π, π]``, task
   command ``u`` with ``‖u‖ ≤ 0.1 m/s``, secondary ``z = k ∇w`` with random ``k``), every installed
   solver, limits raised so that no bound can be active (``v_max = 1e6 rad/s``,
   ``a_max = 1e9 rad/s²``): ``max |v_qp − v_dls|`` [rad/s]. docs/design.md §4 asks for ≤ 1e-6 rad/s.
2. **A scenario where the closed form violates the limits and the QP does not** — no cold start:
   from ``q_home`` the controller tracks the (ramped-in) ellipse with the full 51 mm mismatch and
   ``u = ẋ_d + K (x_d − x̂)``: ``dls`` (closed form, unbounded), ``qp_weighted`` and
   ``qp_strict`` under the default limits (``v_max = 1 rad/s``, ``a_max = 10 rad/s²``). Metrics
   of docs/design.md §8, over-limit counts in particular.
3. **Weighted vs strict priority** — random states with an active, tight box (``v_prev`` random,
   ``a_max dt`` small), a large task command and a large secondary ``z``: task residual
   ``‖J v − u‖`` and secondary distance ``‖v − z‖`` of each form. The strict form must never have
   a larger task residual (up to the solver tolerance).
4. **Step time per solver** — one process, every controller timed on the same states,
   interleaved in a shuffled order each repetition (so drift and caches hit all alike);
   median and p99 per controller and the median as a ratio to the closed form's
   (``DLSController.step``, the same input checks and kinematics).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from qpik.config import ControllerConfig
from qpik.controller import DLSController, QPController, StepStatus
from qpik.dls import dls_step
from qpik.sim.log import Phase
from qpik.sim.simulate import Setup, track, tracking_reference
from qpik.solvers import available_solvers

from .common import default_scenario, exit_main, fmt, markdown_table, metrics_dict, parallel
from .common import save_figure as _save

SEED = 20260512
EQUIV_TOL = 1e-6  # [rad/s], docs/design.md §4


def _with(cfg: ControllerConfig, **update: Any) -> ControllerConfig:
    """A validated copy of ``cfg`` with some fields replaced."""
    return ControllerConfig.from_dict({**cfg.model_dump(exclude_none=True), **update})


def _random_state(robot: Any, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    q = rng.uniform(-np.pi, np.pi, robot.n)
    d = rng.normal(size=3)
    u = d / np.linalg.norm(d) * rng.uniform(0.0, 0.1)  # [m/s]
    return q, u, float(rng.uniform(0.0, 300.0))  # k [rad/s per m³/rad]


# ----------------------------------------------------------------------------- 1. equivalence
def equivalence(n_states: int, rng: np.random.Generator) -> dict[str, Any]:
    """``max |v_qp − v_dls|`` per solver with no bound active (module doc, item 1)."""
    sc = default_scenario()
    robot = sc.build_robot()
    wide = {"v_max": 1e6, "a_max": 1e9, "j_max": 1e12}
    lam = sc.controller.damping
    states = [_random_state(robot, rng) for _ in range(n_states)]
    out: dict[str, Any] = {}
    for solver in available_solvers():
        cfg = ControllerConfig(damping=lam, solver=solver, limits=wide)
        ctrl = QPController(robot, cfg)
        errs, not_optimal = [], 0
        for q, u, k in states:
            _, jac, _, grad = robot.kinematics(q)
            ref = dls_step(jac, u, lam, k * grad)
            res = ctrl.step(q, np.zeros(robot.n), u, k * grad)
            not_optimal += res.status is not StepStatus.OPTIMAL
            errs.append(float(np.max(np.abs(res.v - ref))))
        out[solver] = {
            "max_abs_error": float(np.max(errs)),
            "median_abs_error": float(np.median(errs)),
            "not_optimal_steps": not_optimal,
            "within_tolerance": bool(np.max(errs) <= EQUIV_TOL),
        }
    return {"states": n_states, "damping_m": lam, "tolerance": EQUIV_TOL, "solvers": out}


# ------------------------------------------------------------------ 2. limits violated by DLS
def _no_cold_start_run(setup: Setup, name: str, controller: Any) -> Any:
    loop = setup.new_loop()
    traj = tracking_reference(setup)
    steps = setup.steps(setup.scenario.tracking.duration)
    track(loop, controller, traj, steps, gain=setup.gain)
    end = traj.position(steps * setup.dt)
    return loop.build_log(
        method=name,
        x_home=setup.x_home,
        x_start=setup.x_start,
        handover_index=0,
        x_ref=end,
        x_target=end,
        phase=Phase.TRACKING,
        notes=("no cold start: tracks from q_home with the full mismatch",),
    )


def _violation_one(duration: float, name: str) -> dict[str, Any]:
    sc = default_scenario(tracking={"duration": duration})
    setup = Setup.from_scenario(sc)
    cfg = sc.controller
    ctrl: Any
    if name == "dls":
        ctrl = DLSController(setup.robot, cfg)
    else:
        ctrl = QPController(setup.robot, _with(cfg, priority=name[3:]))
    log = _no_cold_start_run(setup, name, ctrl)
    m = metrics_dict(log, sc)
    speed = np.max(np.abs(log.v_cmd), axis=1)
    return {"metrics": m, "t": log.t[:-1].tolist(), "peak_speed_series": speed.tolist()}


def violation(duration: float, jobs: int, backend: str) -> dict[str, Any]:
    """Closed form vs QP from ``q_home`` without a cold start (module doc, item 2)."""
    names = ("dls", "qp_weighted", "qp_strict")
    res = parallel([(_violation_one, (duration, n)) for n in names], jobs, backend)
    return dict(zip(names, res, strict=True))


# ------------------------------------------------------------------ 3. weighted vs strict
def priority(n_states: int, rng: np.random.Generator) -> dict[str, Any]:
    """Task residual and secondary distance of the weighted and strict forms (item 3).

    The box is the velocity box ``|v| ≤ v_max`` (``a_max`` raised, ``v_prev = 0``), the task
    command is large (0.1-0.3 m/s, above what the box allows in most states) and the secondary
    ``z = 1000 ∇w`` is strong: the weighted form trades task accuracy for ``z``, the strict one
    must not.
    """
    sc = default_scenario()
    robot = sc.build_robot()
    wide_acc = {"a_max": 1e6}
    weighted = QPController(robot, _with(sc.controller, limits=wide_acc))
    strict = QPController(robot, _with(sc.controller, limits=wide_acc, priority="strict"))
    rows = []
    for _ in range(n_states):
        q = rng.uniform(-np.pi, np.pi, robot.n)
        d = rng.normal(size=3)
        u = d / np.linalg.norm(d) * rng.uniform(0.1, 0.3)  # [m/s]
        _, jac, _, grad = robot.kinematics(q)
        z = 1000.0 * grad  # a strong secondary objective [rad/s]
        v0 = np.zeros(robot.n)
        rw = weighted.step(q, v0, u, z)
        rs = strict.step(q, v0, u, z)
        rows.append(
            (
                np.linalg.norm(jac @ rw.v - u),
                np.linalg.norm(jac @ rs.v - u),
                np.linalg.norm(rw.v - z),
                np.linalg.norm(rs.v - z),
                rw.status is StepStatus.BOUND_LIMITED,
            )
        )
    a = np.array(rows, dtype=float)
    tol = 1e-7  # [m/s], solver tolerance on the residual
    gain = (a[:, 0] - a[:, 1]) / np.maximum(a[:, 0], 1e-12)  # relative task-residual reduction
    return {
        "states": n_states,
        "limits": wide_acc,
        "bound_active_share": float(np.mean(a[:, 4])),
        "task_residual_median_weighted": float(np.median(a[:, 0])),
        "task_residual_median_strict": float(np.median(a[:, 1])),
        "secondary_distance_median_weighted": float(np.median(a[:, 2])),
        "secondary_distance_median_strict": float(np.median(a[:, 3])),
        "strict_never_worse_share": float(np.mean(a[:, 1] <= a[:, 0] + tol)),
        "task_residual_relative_gain_median": float(np.median(gain)),
        "task_residual_relative_gain_max": float(np.max(gain)),
        "strict_better_share": float(np.mean(a[:, 1] < a[:, 0] - tol)),
    }


# ------------------------------------------------------------------ 4. step time per solver
def step_times(repetitions: int, rng: np.random.Generator) -> dict[str, Any]:
    """Interleaved step timing of every controller (module doc, item 4)."""
    sc = default_scenario()
    robot = sc.build_robot()
    cfg = sc.controller
    ctrls: dict[str, Any] = {"closed_form": DLSController(robot, cfg)}
    for s in available_solvers():
        ctrls[f"qp_{s}"] = QPController(robot, _with(cfg, solver=s))
    ctrls["qp_daqp_via_qpsolvers"] = QPController(robot, _with(cfg, fast_path=False))
    ctrls["qp_daqp_strict"] = QPController(robot, _with(cfg, priority="strict"))
    states = []
    for _ in range(64):
        q = rng.uniform(-2.0, 2.0, robot.n)
        v_prev = rng.uniform(-0.5, 0.5, robot.n)
        d = rng.normal(size=3)
        states.append((q, v_prev, d / np.linalg.norm(d) * rng.uniform(0, 0.05)))
    names = list(ctrls)
    times: dict[str, list[float]] = {n: [] for n in names}
    active = 0
    for r in range(repetitions):
        q, v_prev, u = states[r % len(states)]
        for i in rng.permutation(len(names)):
            name = names[i]
            t0 = time.perf_counter()
            res = ctrls[name].step(q, v_prev, u)
            times[name].append(time.perf_counter() - t0)
            active += name == "qp_daqp" and res.status is not StepStatus.OPTIMAL
    base = float(np.median(times["closed_form"]))
    out = {
        n: {
            "median_s": float(np.median(t)),
            "p99_s": float(np.percentile(t, 99)),
            "ratio_to_closed_form": float(np.median(t)) / base,
        }
        for n, t in times.items()
    }
    # the public dls_step (validates its inputs; kinematics computed once outside the timing)
    _, jac, _, grad = robot.kinematics(states[0][0])
    bare = []
    for _ in range(repetitions):
        t0 = time.perf_counter()
        dls_step(jac, states[0][2], cfg.damping, grad)
        bare.append(time.perf_counter() - t0)
    out["dls_step_public_validated"] = {
        "median_s": float(np.median(bare)),
        "p99_s": float(np.percentile(bare, 99)),
        "ratio_to_closed_form": float(np.median(bare)) / base,
    }
    return {
        "repetitions": repetitions,
        "bound_active_share_daqp": active / repetitions,
        "controllers": out,
    }


# ----------------------------------------------------------------------------- report
def _figure(viol: dict[str, Any], times: dict[str, Any], out: Path, v_max: float) -> str:
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 3.8))
    for name, ls in (("dls", "--"), ("qp_weighted", "-"), ("qp_strict", ":")):
        d = viol[name]
        a0.semilogy(d["t"], np.maximum(d["peak_speed_series"], 1e-6), ls=ls, label=name)
    a0.axhline(v_max, color="gray", lw=0.8, ls="--", label=f"v_max = {v_max:g} rad/s")
    a0.set_xlabel("time t [s]")
    a0.set_ylabel("max_i |q̇_i| commanded [rad/s] (log)")
    a0.set_title("no cold start, full 51 mm mismatch: closed form vs QP", fontsize=9)
    a0.grid(True, alpha=0.3)
    a0.legend(fontsize=7, loc="upper right")
    c = times["controllers"]
    names = sorted(c, key=lambda n: c[n]["median_s"])
    med = [c[n]["median_s"] * 1e6 for n in names]
    p99 = [c[n]["p99_s"] * 1e6 for n in names]
    y = np.arange(len(names))
    a1.barh(y, med, color="tab:blue", label="median")
    a1.plot(p99, y, "k|", ms=10, label="p99")
    a1.set_yticks(y, names, fontsize=7)
    a1.set_xscale("log")
    a1.set_xlabel("wall time per control step [µs] (log)")
    a1.set_title("step time per solver (interleaved, one process)", fontsize=9)
    a1.legend(fontsize=7, loc="lower right")
    a1.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    return _save(fig, out, "qp_vs_closed_form")


def tables_markdown(result: dict[str, Any]) -> dict[str, str]:
    """Markdown tables of the four parts."""
    eq = result["equivalence"]["solvers"]
    t_eq = markdown_table(
        ["solver", "max |v_qp − v_dls| [rad/s]", "median [rad/s]", "≤ 1e-6?"],
        [
            [s, fmt(d["max_abs_error"]), fmt(d["median_abs_error"]), d["within_tolerance"]]
            for s, d in eq.items()
        ],
    )
    rows = []
    for name, d in result["violation"].items():
        m = d["metrics"]
        rows.append(
            [
                name,
                fmt(m["peak_speed_cmd"]),
                fmt(m["peak_accel_cmd"]),
                m["over_limits"].get("velocity_commanded", 0)
                + m["over_limits"].get("acceleration_commanded", 0),
                m["over_limits"].get("jerk_commanded", 0),
                fmt(m["max_path_deviation"], scale=1e3),
                fmt(m["sync_time"]),
            ]
        )
    t_viol = markdown_table(
        [
            "controller",
            "peak |q̇| [rad/s]",
            "peak |q̈| [rad/s²]",
            "samples over v/a limits (cmd)",
            "samples over jerk limit (cmd, not enforced)",
            "max line deviation [mm]",
            "sync time [s]",
        ],
        rows,
    )
    c = result["step_time"]["controllers"]
    t_time = markdown_table(
        ["controller", "median [µs]", "p99 [µs]", "median / closed form"],
        [
            [
                n,
                fmt(d["median_s"], scale=1e6),
                fmt(d["p99_s"], scale=1e6),
                fmt(d["ratio_to_closed_form"]),
            ]
            for n, d in sorted(c.items(), key=lambda kv: kv[1]["median_s"])
        ],
    )
    p = result["priority"]
    t_pri = markdown_table(
        [
            "form",
            "median task residual ‖Jv − u‖ [m/s]",
            "median ‖v − z‖ [rad/s]",
            "task residual lower than weighted (share of states; median / max relative gain)",
        ],
        [
            [
                "weighted",
                fmt(p["task_residual_median_weighted"]),
                fmt(p["secondary_distance_median_weighted"]),
                "-",
            ],
            [
                "strict",
                fmt(p["task_residual_median_strict"]),
                fmt(p["secondary_distance_median_strict"]),
                f"{p['strict_better_share']:.0%}; {fmt(p['task_residual_relative_gain_median'])}"
                f" / {fmt(p['task_residual_relative_gain_max'])}",
            ],
        ],
    )
    return {"equivalence": t_eq, "violation": t_viol, "priority": t_pri, "step_time": t_time}


def run(
    out_dir: str | Path, quick: bool = False, *, jobs: int = 1, backend: str = "loky", **_: Any
) -> dict[str, Any]:
    """All four parts (module doc)."""
    out = Path(out_dir)
    rng = np.random.default_rng(SEED)
    result: dict[str, Any] = {
        "equivalence": equivalence(40 if quick else 400, rng),
        "violation": violation(0.6 if quick else 2.0, jobs, backend),
        "priority": priority(40 if quick else 400, rng),
        "step_time": step_times(200 if quick else 1500, rng),
    }
    v_max = float(np.max(default_scenario().build_robot().limits.v_max))
    result["figures"] = [_figure(result["violation"], result["step_time"], out, v_max)]
    for d in result["violation"].values():  # keep the JSON small: the series are in the figure
        d.pop("t")
        d.pop("peak_speed_series")
    result["markdown"] = tables_markdown(result)
    return result


if __name__ == "__main__":
    exit_main(run, "qp_vs_closed_form")
