r"""Status audit: closed loops over every built-in arm, period, priority, jerk setting and solver.

Each loop integrates ``q ← q + v dt`` from a random pose at rest toward reachable targets that
switch every quarter of the loop, alternately far (anywhere in the joint range) and near
(``x(q + N(0, 0.05² I))``) (``u = K (x* − x)``, ``K = 20 s⁻¹``, ``z = k ∇w``), and checks
every command with its own checker, from the commanded samples only:

* **violations** — position outside ``[q_min, q_max]`` by more than ``POS_TOL``; ``|v| > v_max
  + VEL_TOL``; ``|v − v_prev| / dt > a_max + ACC_TOL``; with jerk on,
  ``|a − a_prev| / dt > j_max + JERK_TOL`` on steps whose box did not report a relaxed jerk
  (``JointBox.jerk_relaxed``; those are counted apart);
* **mislabelled statuses** — ``OPTIMAL`` but farther than ``OPTIMAL_TOL`` from the closed-form
  reference, or ``BOUND_LIMITED`` while that reference lies inside the box by more than
  ``ACTIVE_TOL`` on every joint (then it is the QP's optimum and no bound is active). The
  reference is ``dls_step(J, u, λ, z)`` for the weighted priority; for the strict priority it
  is the lexicographic optimum without bounds, ``v₁ = dls_step(J, u, ε)``,
  ``v = z + J⁺ (J v₁ − J z)``, compared with ``OPTIMAL_TOL + √3 ‖J⁺‖ δ`` (``δ`` the stage-2
  slack ``1e-9 (1 + ‖u‖)`` m/s);
* **fallback rate** per solver and priority.

Run: ``python -m experiments.status_audit --out DIR [--quick] [--jobs N]``; writes
``status_audit.json``, ``status_audit_loops.json`` (per loop) and ``status_audit.md`` (the
table). With ``QPIK_HOTPATH=0`` in the environment every step runs on the general path
(:mod:`qpik.hotpath`).
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np

from experiments.common import exit_main, parallel, write_json
from qpik import ControllerConfig, QPController, StepStatus, available_solvers, dls_step
from qpik.controller import ACTIVE_TOL
from qpik.robots import BUILTIN
from qpik.sim.report import markdown_table

POS_TOL = 1e-9  # [rad]
VEL_TOL = 1e-9  # [rad/s]
ACC_TOL = 1e-6  # [rad/s²] (rounding of (v − v_prev)/dt at dt = 1 ms: ~1e-13)
JERK_TOL = 1e-3  # [rad/s³] (rounding of a second difference at dt = 1 ms: ~1e-10)
OPTIMAL_TOL = 1e-6  # [rad/s]
GAIN = 20.0  # [1/s] task feedback gain
NULLSPACE_GAIN = 0.5  # [rad/s per m³]
DAMPINGS = (1e-4, 1e-3, 1e-2)  # [m], cycled over the loops
DTS = (1e-3, 4e-3, 1e-2)  # [s]
STRICT_REG = 1e-5  # [m] ControllerConfig.strict_regularization default


def _reference(
    jac: np.ndarray, u: np.ndarray, z: np.ndarray, lam: float, priority: str
) -> tuple[np.ndarray, float]:
    """The closed-form step without bounds and the tolerance it is held to (module doc)."""
    if priority == "weighted":
        return dls_step(jac, u, lam, z), OPTIMAL_TOL
    v1 = dls_step(jac, u, STRICT_REG)
    pinv = np.linalg.pinv(jac)
    delta = 1e-9 + 1e-9 * float(np.linalg.norm(u))
    return z + pinv @ (jac @ v1 - jac @ z), OPTIMAL_TOL + np.sqrt(3.0) * np.linalg.norm(
        pinv, 2
    ) * delta


def loop(
    arm: str, dt: float, priority: str, jerk: bool, solver: str, steps: int, seed: int
) -> dict[str, Any]:
    """One closed loop; its counts (module doc)."""
    rng = np.random.default_rng(seed)
    robot = BUILTIN[arm]()
    lim = robot.limits
    use_jerk = jerk and lim.j_max is not None
    lam = DAMPINGS[seed % len(DAMPINGS)]
    cfg = ControllerConfig(
        solver=solver,
        priority=priority,
        dt=dt,
        use_jerk=use_jerk,
        damping=lam,
        nullspace_gain=NULLSPACE_GAIN,
    )
    ctrl = QPController(robot, cfg)
    lo, hi = np.maximum(lim.q_min, -np.pi), np.minimum(lim.q_max, np.pi)
    q = rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))
    v, a = np.zeros(robot.n), np.zeros(robot.n)
    counts = dict.fromkeys(
        (
            "steps",
            "pos",
            "vel",
            "acc",
            "jerk",
            "jerk_relaxed",
            "fallback",
            "unreachable",
            "optimal",
            "bound_limited",
            "mislabel_optimal",
            "mislabel_bound",
        ),
        0,
    )
    worst_optimal = 0.0
    switch = max(steps // 4, 1)
    for k in range(steps):
        if k % switch == 0:
            # reachable, alternately far (the box saturates) and near (it mostly does not)
            far = (k // switch) % 2 == 0
            q_t = (
                rng.uniform(lo, hi) if far else np.clip(q + rng.normal(0.0, 0.05, q.shape), lo, hi)
            )
            target = robot.position(q_t)  # [m]
        x, jac, _w, grad = robot.kinematics(q)
        u = GAIN * (target - x)
        z = NULLSPACE_GAIN * grad
        res = ctrl.step(q, v, u, z, a_prev=a if use_jerk else None)
        v_new = res.v
        a_new = (v_new - v) / dt
        q = q + v_new * dt
        counts["steps"] += 1
        counts["pos"] += int(np.any((q < lim.q_min - POS_TOL) | (q > lim.q_max + POS_TOL)))
        counts["vel"] += int(np.any(np.abs(v_new) > lim.v_max + VEL_TOL))
        counts["acc"] += int(np.any(np.abs(a_new) > lim.a_max + ACC_TOL))
        if use_jerk:
            over = np.abs(a_new - a) / dt > lim.j_max + JERK_TOL  # type: ignore[operator]
            relaxed = np.asarray(res.box.jerk_relaxed, dtype=bool)
            counts["jerk"] += int(np.any(over & ~relaxed))
            counts["jerk_relaxed"] += int(np.any(over & relaxed))
        status = res.status
        ref, tol = _reference(jac, u, z, lam, priority)
        if status is StepStatus.FALLBACK:
            counts["fallback"] += 1
        elif status is StepStatus.UNREACHABLE:
            counts["unreachable"] += 1
        elif status is StepStatus.OPTIMAL:
            counts["optimal"] += 1
            err = float(np.max(np.abs(v_new - ref)))
            worst_optimal = max(worst_optimal, err)
            counts["mislabel_optimal"] += int(err > tol)
        else:
            counts["bound_limited"] += 1
            inside = np.all((ref > res.box.lo + ACTIVE_TOL) & (ref < res.box.hi - ACTIVE_TOL))
            counts["mislabel_bound"] += int(bool(inside) and res.scale == 1.0)
        v, a = v_new, a_new
    return {
        "arm": arm,
        "dt": dt,
        "priority": priority,
        "jerk": use_jerk,
        "solver": solver,
        "damping": lam,
        "seed": seed,
        **counts,
        "worst_optimal_error": worst_optimal,
    }


def _table(loops: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], str]:
    """Totals per (solver, priority) and their markdown table."""
    keys = (
        "steps",
        "pos",
        "vel",
        "acc",
        "jerk",
        "jerk_relaxed",
        "fallback",
        "mislabel_optimal",
        "mislabel_bound",
        "optimal",
        "bound_limited",
        "unreachable",
    )
    rows, out = [], []
    for solver, priority in sorted({(r["solver"], r["priority"]) for r in loops}):
        sel = [r for r in loops if r["solver"] == solver and r["priority"] == priority]
        tot = {k: sum(r[k] for r in sel) for k in keys}
        worst = max(r["worst_optimal_error"] for r in sel)
        out.append({"solver": solver, "priority": priority, **tot, "worst_optimal_error": worst})
        rows.append(
            [
                solver,
                priority,
                tot["steps"],
                tot["pos"] + tot["vel"] + tot["acc"] + tot["jerk"],
                tot["jerk_relaxed"],
                tot["mislabel_optimal"],
                tot["mislabel_bound"],
                f"{100.0 * tot['fallback'] / max(tot['steps'], 1):.2f} %",
                tot["optimal"],
                tot["bound_limited"],
                tot["unreachable"],
                f"{worst:.1e}",
            ]
        )
    header = [
        "solver",
        "priority",
        "steps",
        "violations",
        "jerk (relaxed box)",
        "mislabelled OPTIMAL",
        "mislabelled BOUND_LIMITED",
        "fallback",
        "OPTIMAL",
        "BOUND_LIMITED",
        "UNREACHABLE",
        "worst OPTIMAL error [rad/s]",
    ]
    return out, markdown_table(header, rows)


def run(out_dir: Path, quick: bool, jobs: int = 1, backend: str = "loky") -> dict[str, Any]:
    """Closed loops over arms × dt × priority × jerk × solvers; violations, mislabels, fallbacks."""
    steps = 240 if quick else 2000
    solvers = available_solvers()
    combos = list(itertools.product(sorted(BUILTIN), DTS, ("weighted", "strict"), (False, True)))
    tasks = [
        (loop, (arm, dt, prio, jerk, solver, steps, seed))
        for seed, (arm, dt, prio, jerk) in enumerate(combos)
        for solver in solvers
    ]
    loops = parallel(tasks, jobs=jobs, backend=backend)
    totals, table = _table(loops)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "status_audit.md").write_text(table + "\n")
    write_json(out_dir / "status_audit_loops.json", loops)
    steps_all = sum(r["steps"] for r in loops)
    bad = sum(r["pos"] + r["vel"] + r["acc"] + r["jerk"] for r in loops)
    mis = sum(r["mislabel_optimal"] + r["mislabel_bound"] for r in loops)
    return {
        "steps_per_loop": steps,
        "loops": len(loops),
        "totals": totals,
        "summary": [
            f"{len(loops)} loops, {steps_all} steps checked, {bad} steps with a violation, "
            f"{mis} mislabelled statuses",
            *table.splitlines(),
        ],
    }


if __name__ == "__main__":
    exit_main(run, "status_audit")
