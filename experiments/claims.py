"""The claims table: every number of the paper beside ours, with a verdict.

Inputs: the outputs of :mod:`experiments.paper_figures`, :mod:`experiments.damping_table` and
(optional) :mod:`experiments.qp_vs_closed_form` / :mod:`experiments.monte_carlo`, passed as
``results`` by ``qpik reproduce`` (run alone, this module runs the two it needs). It computes
itself: forward kinematics of ``q_home``, manipulability readings (workspace maximum, maximum over
the self-motion at the trajectory start), wall times of the static cold start and of the closed-form
step, and the FLOP count (:mod:`experiments.flop_count`).

"Holds" for a number the paper calls approximate means within ``REL_TOL`` (25 %) of it; for a
bound ("< 0.1 mm", "> 98 %") it means the bound is met. A claim whose value depends on something
the paper does not state, or on its platform, is "not checkable", with our value given.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

from qpik.cold_start import static_cold_start
from qpik.controller import DLSController
from qpik.dls import dls_step
from qpik.sim.report import Claim, Verdict

from . import flop_count
from .common import PAPER_REACH, default_scenario, exit_main, fmt
from .damping_table import PAPER_TABLE3

REL_TOL = 0.25
PAPER_POINT_MM = np.array([35.4, 19.3, 130.1])
L3 = PAPER_REACH**3


def _near(x: float, target: float, rel: float = REL_TOL) -> bool:
    return x is not None and math.isfinite(x) and abs(x - target) <= rel * abs(target)


def _v(ok: bool) -> Verdict:
    return Verdict.HOLDS if ok else Verdict.DOES_NOT_HOLD


# ----------------------------------------------------------------------------- own numbers
def fk_numbers() -> dict[str, Any]:
    """FK of the paper's home pose under the two readings of its 4-entry ``q_home``."""
    sc = default_scenario()
    robot = sc.build_robot()
    x5 = robot.position(np.full(5, 0.5)) * 1e3
    x4 = robot.position(np.array([0.5, 0.5, 0.5, 0.5, 0.0])) * 1e3
    start = np.asarray(sc.trajectory.start) * 1e3
    return {
        "x_q05_mm": x5.tolist(),
        "x_q05_4entries_q5_0_mm": x4.tolist(),
        "paper_point_mm": PAPER_POINT_MM.tolist(),
        "paper_point_from_base_mm": float(np.linalg.norm(PAPER_POINT_MM)),
        "reach_mm": PAPER_REACH * 1e3,
        "fk_error_mm": float(np.linalg.norm(x5 - PAPER_POINT_MM)),
        "mismatch_paper_point_mm": float(np.linalg.norm(PAPER_POINT_MM - start)),
        "mismatch_table1_mm": float(np.linalg.norm(x5 - start)),
        "mismatch_4entries_mm": float(np.linalg.norm(x4 - start)),
    }


def manipulability_numbers(static: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """``w`` maxima: over the workspace, and over the self-motion at the trajectory start."""
    sc = default_scenario()
    robot = sc.build_robot()
    x0 = np.asarray(sc.trajectory.start)
    starts = rng.uniform(-np.pi, np.pi, (12, robot.n))
    best = max(
        minimize(lambda q: -robot.manipulability(q), s, method="BFGS").fun * -1 for s in starts
    )
    cons = {"type": "eq", "fun": lambda q: (robot.position(q) - x0) * 1e3}
    at_start = []
    for s in [np.asarray(static["si"]["q_star"]), *starts[:8]]:
        r = minimize(
            lambda q: -robot.manipulability(q) * 1e4, s, constraints=[cons], method="SLSQP"
        )
        if r.success and np.linalg.norm(robot.position(r.x) - x0) < 1e-6:
            at_start.append(robot.manipulability(r.x))
    shares = {}
    for label, q in (("q_home", sc.home(robot)), ("q_star", np.asarray(static["si"]["q_star"]))):
        _, jac, _, grad = robot.kinematics(q)
        proj = np.eye(robot.n) - np.linalg.pinv(jac) @ jac
        shares[label] = float(np.linalg.norm(proj @ grad) / np.linalg.norm(grad))
    w_home = static["si"]["w_before_m3"]
    w_after = static["si"]["w_after_m3"]
    w_start_max = max(at_start) if at_start else math.nan
    return {
        "w_home_m3": w_home,
        "w_after_static_m3": w_after,
        "w_after_static_no_nullspace_m3": static["no_nullspace"]["w_after_m3"],
        "w_after_static_normalised_20_m3": static["normalised_20"]["w_after_m3"],
        "w_workspace_max_m3": best,
        "w_start_selfmotion_max_m3": w_start_max,
        "nullspace_share_of_gradient": shares,
        "mm_reading_static": {
            "status": static["mm"]["status"],
            "max_dq_rad": static["mm"]["max_dq_rad"],
            "w_after_m3": static["mm"]["w_after_m3"],
        },
        "readings": {
            "m3": {"home": w_home, "after": w_after, "max": best},
            "mm3": {"home": w_home * 1e9, "after": w_after * 1e9, "max": best * 1e9},
            "per_L3": {"home": w_home / L3, "after": w_after / L3, "max": best / L3},
            "per_wmax": {"home": w_home / best, "after": w_after / best, "max": 1.0},
        },
    }


def timing_numbers(repetitions: int) -> dict[str, Any]:
    """Median wall times of the static cold start and of one closed-form step [s]."""
    sc = default_scenario()
    robot = sc.build_robot()
    q0, x0 = sc.home(robot), np.asarray(sc.trajectory.start)
    cs = sc.cold_start
    ctrl = DLSController(robot, sc.controller)
    zero = np.zeros(robot.n)
    to_eps, twenty, step, ctrl_step = [], [], [], []
    for _ in range(repetitions):
        t0 = time.perf_counter()
        r = static_cold_start(robot, q0, x0, damping=cs.static_damping, nullspace_gain=0.05)
        to_eps.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        static_cold_start(robot, q0, x0, damping=0.01, nullspace_gain=0.05, tolerance=1e-300)
        twenty.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        x, jac, _, grad = robot.kinematics(q0)
        dls_step(jac, x0 - x, 0.01, 0.05 * grad)
        step.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ctrl.step(q0, zero, x0 - x)
        ctrl_step.append(time.perf_counter() - t0)
    return {
        "repetitions": repetitions,
        "static_to_eps_median_s": float(np.median(to_eps)),
        "static_to_eps_iterations": r.iterations,
        "static_20_iterations_median_s": float(np.median(twenty)),
        "closed_form_iteration_median_s": float(np.median(step)),
        "dls_controller_step_median_s": float(np.median(ctrl_step)),
    }


# ----------------------------------------------------------------------------- the claims
def build_claims(results: dict[str, Any], own: dict[str, Any]) -> list[Claim]:
    """Every claim row (module doc)."""
    pf, dtab = results["paper_figures"], results["damping_table"]
    kn, methods, static = pf["key_numbers"], pf["methods"], pf["static"]
    scen = pf["scenario"]
    dt_ms = scen["dt_s"] * 1e3
    fk, mw, tm, fl = own["fk"], own["manipulability"], own["timing"], own["flops"]
    rows_m = {r["lambda"]: r for r in dtab["rows"]["m"]}
    rows_mm = {r["lambda"]: r for r in dtab["rows"]["mm"]}
    lit = rows_m[0.01]  # λ = 0.01 m, tracking from rest at q* (the paper's literal hand-over)
    claims: list[Claim] = []
    add = claims.append
    setting = (
        f"default scenario: dt = {dt_ms:g} ms, K = {scen['gain_per_s']:g} /s, T_d = "
        f"{scen['lag_s'] * 1e3:g} ms, σ = {scen['noise_std_m'] * 1e3:g} mm, ellipse in z = 60 mm, "
        "period 5 s"
    )

    x5 = fk["x_q05_mm"]
    add(
        Claim(
            "fk_q_home",
            "FK of q_home = 0.5 rad: end effector at (35.4, 19.3, 130.1) mm",
            "(35.4, 19.3, 130.1) mm",
            f"({x5[0]:.2f}, {x5[1]:.2f}, {x5[2]:.2f}) mm",
            "Table 1 standard DH, L = 45/35/30/25 mm, q = 0.5 rad on all 5 joints (the paper "
            "lists 4 entries; q5 = 0 gives "
            + "({:.1f}, {:.1f}, {:.1f}) mm)".format(*fk["x_q05_4entries_q5_0_mm"]),
            _v(fk["fk_error_mm"] < 0.5),
            f"Ours is {fk['fk_error_mm']:.1f} mm from the paper's point, which is "
            f"{fk['paper_point_from_base_mm']:.1f} mm from the base, beyond the "
            f"{fk['reach_mm']:.0f} mm total reach: no configuration of Table 1 reaches it.",
            fk,
        )
    )
    add(
        Claim(
            "mismatch_78_9",
            "initial mismatch ΔP ≈ 78.9 mm to the start (70, 30, 60) mm",
            "78.9 mm",
            f"{fk['mismatch_table1_mm']:.1f} mm (from the paper's stated point: "
            f"{fk['mismatch_paper_point_mm']:.1f} mm)",
            "distance from x(q_home) of Table 1 to the trajectory start",
            _v(_near(fk["mismatch_table1_mm"], 78.9, 0.01)),
            "78.9 mm is the distance from the paper's (unreachable) point; the arm it specifies "
            f"starts {fk['mismatch_table1_mm']:.1f} mm away, so every experiment here has the "
            "smaller mismatch.",
        )
    )
    lm, lml = kn.get("lm", {}), kn.get("lm_loop", {})
    dq = lm.get("first_step_dq", math.nan)
    add(
        Claim(
            "lm_spike_12_5",
            "direct LM at t = 0 gives a 12.5 rad/s velocity spike",
            "12.5 rad/s",
            f"{fmt(lm.get('first_step_speed'))} rad/s (direct, dt = {dt_ms:g} ms); "
            f"{fmt(lml.get('first_step_speed'))} rad/s (LM + joint P loop, K_q = 10 /s)",
            "LM solves the full mismatch in the first step: spike = max|Δq|/dt with "
            f"max|Δq| = {fmt(dq)} rad",
            Verdict.NOT_CHECKABLE,
            f"The spike scales as 1/dt (or with the joint-loop gain), which the paper does not "
            f"state; 12.5 rad/s corresponds to dt = {fmt(dq / 12.5 * 1e3)} ms; at any of these it "
            "exceeds a UR5-class limit (π rad/s), as the paper says.",
            {"first_step_dq_rad": dq, "dt_for_12_5_s": dq / 12.5},
        )
    )
    v_lit = lit["fusion"]["initial_speed"]
    v_tel = kn["paper"]["peak_speed_tracking_first_50ms"]
    period_for = 5.0 * v_lit / 0.18
    add(
        Claim(
            "cold_start_velocity_0_18",
            "after the Cold-Start the initial joint velocity is 0.18 rad/s",
            "0.18 rad/s",
            f"{fmt(v_lit)} rad/s (tracking from rest at q*); {fmt(v_tel)} rad/s when the jump "
            f"to q* goes through the {scen['lag_s'] * 1e3:g} ms lag; qpik: 0 at the handover, "
            f"peak {fmt(methods['qpik']['peak_speed_cmd'])} rad/s",
            f"{setting}; trajectory clock at full speed from the handover (no ramp), "
            "λ = 0.01 m, fusion feedback",
            Verdict.NOT_CHECKABLE,
            "The initial velocity is J⁺ẋ_d(0), set by the ellipse period the paper omits; our "
            f"5 s period gives {fmt(v_lit)} rad/s (0.18 rad/s at a {fmt(period_for)} s period), "
            "but executing the jump through the paper's own lag gives a spike instead.",
            {"literal": v_lit, "through_lag": v_tel, "period_for_0_18_s": period_for},
        )
    )
    v_lm = lm.get("first_step_speed", math.nan)
    red_lit, red_tel = 1 - v_lit / v_lm, 1 - v_tel / v_lm
    add(
        Claim(
            "reduction_98",
            "the initial velocity is reduced by over 98 % versus standard LM",
            "> 98 % (0.18 vs 12.5 rad/s: 98.6 %)",
            f"{red_lit:.2%} (from rest at q*); {red_tel:.2%} (jump through the lag)",
            "1 − v_cold-start / v_LM with both measured in the same scenario",
            _v(red_lit > 0.98),
            "Against a 1 ms LM spike any bounded start is a >98 % reduction; the ratio compares "
            "a dt-dependent spike with a period-dependent velocity, so it says little, and "
            "the jump through the lag only reaches " + f"{red_tel:.1%}.",
        )
    )
    a_lit = lit["fusion"]["peak_accel"]
    a_lit_meas = lit["measurement"]["peak_accel"]
    add(
        Claim(
            "max_accel_5_2",
            "maximum joint acceleration bounded at 5.2 rad/s²",
            "5.2 rad/s²",
            f"{fmt(a_lit)} rad/s² (from rest at q*, fusion); {fmt(a_lit_meas)} rad/s² (raw "
            f"measurement); qpik {fmt(methods['qpik']['peak_accel_cmd'])} rad/s²",
            f"{setting}; commanded acceleration by finite differences at dt",
            _v(a_lit <= 5.2 * (1 + REL_TOL)),
            "Starting the trajectory at full speed from rest is a velocity step within one "
            "control period, i.e. |q̇(0)|/dt; only a ramp-in (as in qpik) keeps the start at a "
            "few rad/s².",
        )
    )
    dev_q = methods["quintic"]["max_path_deviation"] * 1e3
    pooled = results.get("monte_carlo", {}).get("summary", {})
    mc = pooled.get("quintic", {})
    mc_txt = ""
    if mc.get("line_deviation"):
        mc_txt = (
            f"; over {mc['runs']} random homes median "
            f"{fmt(mc['line_deviation']['median'], scale=1e3)}, max "
            f"{fmt(mc['line_deviation']['max'], scale=1e3)} mm"
            f" ({mc.get('fallback_runs', 0)} with a fallback)"
        )
    ours = pooled.get("qpik", {})
    if ours.get("line_moves"):
        line, took = ours["line_moves"]["line_deviation"], ours.get("with_fallback")
        mc_txt += (
            f"; qpik over the {ours['runs']} random homes of the Monte Carlo: max "
            f"{fmt(line['max'], scale=1e3)} mm on its {ours['line_moves']['runs']} line moves, "
            f"{ours['fallback_runs']} took a fallback (the joint-space move of an infeasible "
            "line)" + (f", max {fmt(took['line_deviation']['max'], scale=1e3)} mm" if took else "")
        )
    add(
        Claim(
            "quintic_wandering_14_2",
            "quintic joint-space planning wanders up to 14.2 mm from the line",
            "14.2 mm",
            f"{dev_q:.2f} mm{mc_txt}; qpik {methods['qpik']['max_path_deviation'] * 1e3:.3f} mm",
            "max distance of the actual end effector from the segment x(q_home)→x_start, quintic "
            "rest-to-rest to the paper's q*, time-optimal within the limits",
            _v(_near(dev_q, 14.2)),
            "The wandering is real but its size depends on q_home and q*; from the Table 1 pose "
            f"(51 mm mismatch, not 78.9 mm) it is {dev_q:.1f} mm.",
        )
    )
    st = static["si"]
    add(
        Claim(
            "convergence_0_1mm",
            "the Cold-Start reduces the mismatch below 0.1 mm (ε, at most 20 iterations)",
            "< 0.1 mm",
            f"{st['errors_m'][-1] * 1e3:.3f} mm after {st['iterations']} iterations; qpik "
            f"motion: {fmt(methods['qpik']['info'].get('cold_start_final_error'), scale=1e3)} mm "
            "at the handover",
            "static DLS iterations, λ = 0.01 m, k = 0.05 (SI)",
            _v(st["errors_m"][-1] < 1e-4 and st["iterations"] <= 20),
            "The static iteration converges quickly (it is Gauss-Newton-like at this λ); it is "
            "an IK computation, the arm still has to move there.",
        )
    )
    e_meas = methods["paper_measurement"]["tracking_rms_true"] * 1e3
    e_fus = methods["paper"]["tracking_rms_true"] * 1e3
    add(
        Claim(
            "tracking_0_04mm",
            "tracking precision ≈ 0.04 mm under σ = 0.5 mm noise",
            "≈ 0.04 mm",
            f"{e_meas:.3f} mm RMS with raw measurement feedback; {e_fus:.3f} mm with the fusion "
            f"estimate; qpik {methods['qpik']['tracking_rms_true'] * 1e3:.3f} mm",
            f"{setting}; RMS of the true error x_d − x(q_act) from 0.5 s after the handover",
            _v(_near(e_meas, 0.04)),
            "With the noisy measurement fed back as the paper describes, noise passes through "
            "K = 50 /s into the motion; 0.04 mm needs a filter the paper does not mention.",
        )
    )
    r = mw["readings"]
    ns_gain = abs(mw["w_after_static_m3"] - mw["w_after_static_no_nullspace_m3"])
    add(
        Claim(
            "manipulability_0_12_0_35",
            "null space raises manipulability from 0.12 (plain DLS) to 0.35",
            "0.12 → 0.35 (no unit)",
            f"m³: {r['m3']['home']:.3g} → {r['m3']['after']:.3g}; w/L³: "
            f"{r['per_L3']['home']:.3f} → {r['per_L3']['after']:.3f}; w/w_max: "
            f"{r['per_wmax']['home']:.3f} → {r['per_wmax']['after']:.3f}; without null space "
            f"the same to {ns_gain:.1e} m³",
            "readings m³, mm³ (×1e9), w/L³ (L = 135 mm reach), w/w_max (workspace max "
            f"{mw['w_workspace_max_m3']:.3g} m³); k = 0.05 in SI, normalised and mm units",
            Verdict.DOES_NOT_HOLD,
            "No reading gives both numbers: w/L³ starts near 0.12 but the rise comes from the "
            f"task iterations, not the null space ({ns_gain / mw['w_after_static_m3']:.0e} "
            "relative), and 0.35 L³ exceeds the "
            f"workspace maximum {r['per_L3']['max']:.3f} L³; at the start point the self-motion "
            f"allows at most {mw['w_start_selfmotion_max_m3'] / L3:.3f} L³ (only "
            f"{mw['nullspace_share_of_gradient']['q_home']:.1%} of ∇w lies in the null space at "
            "q_home); read in mm, k∇w moves the joints by "
            f"{mw['mm_reading_static']['max_dq_rad']:.3g} rad per iteration and the iteration "
            f"ends {mw['mm_reading_static']['status'].replace('_', ' ')}.",
            mw,
        )
    )
    pk = kn["paper"]
    lo, hi = pk["w_tracking_min"], pk["w_tracking_max"]
    add(
        Claim(
            "manipulability_range_tracking",
            "manipulability stays within [0.12, 0.45] during tracking",
            "[0.12, 0.45] (no unit)",
            f"[{lo / L3:.3f}, {hi / L3:.3f}] w/L³; [{lo / mw['w_workspace_max_m3']:.3f}, "
            f"{hi / mw['w_workspace_max_m3']:.3f}] w/w_max; [{lo:.3g}, {hi:.3g}] m³",
            "w of the actual configuration over the tracking phase of the paper's method",
            Verdict.DOES_NOT_HOLD,
            "The arm stays well-conditioned (no singularity), but neither normalisation matches "
            "the interval, and 0.45 L³ is above the workspace maximum.",
        )
    )
    for lam in dtab["lambdas"]:
        a, b = rows_mm[lam], rows_m[lam]
        p_it, p_v, p_e = PAPER_TABLE3[lam]
        ours = [
            (
                name,
                row["iterations"],
                row["measurement"]["peak_speed"],
                row["measurement"]["steady_error_rms"] * 1e3,
            )
            for name, row in (("mm", a), ("m", b))
        ]
        ok = any(_near(it, p_it) and _near(v, p_v) and _near(e, p_e) for _, it, v, e in ours)
        add(
            Claim(
                "table3_lambda_" + f"{lam:.0e}".replace("e-0", "e-"),
                f"Table 3, λ = {lam:g}: iterations, peak velocity, steady-state error",
                f"{p_it} it., {p_v:g} rad/s, {p_e:g} mm",
                "; ".join(
                    f"λ in {n}: {it} it., {fmt(v)} rad/s, {fmt(e)} mm" for n, it, v, e in ours
                ),
                "static iterations to 0.1 mm (cap 100), then tracking from rest at q* with λ, "
                "raw measurement feedback, peak |q̇| over tracking, RMS true error from 0.5 s",
                _v(ok),
                _table3_reason(lam, ours),
            )
        )
    add(
        Claim(
            "cold_start_time_15_5ms",
            "Cold-Start takes 15.5 ms on average (WCET bounded by 20 iterations)",
            "15.5 ms (Mathematica, i7-12700H)",
            f"{tm['static_to_eps_median_s'] * 1e3:.2f} ms for {tm['static_to_eps_iterations']} "
            f"iterations, {tm['static_20_iterations_median_s'] * 1e3:.2f} ms for 20 (Python, "
            "this machine); the executed qpik transition lasts "
            f"{fmt(methods['qpik']['handover_time'])} s",
            "median wall time over repeated runs in one process",
            Verdict.NOT_CHECKABLE,
            "Wall time depends on the platform; ours is far below 15.5 ms, but the static "
            "computation is not the cost that matters: a real arm needs seconds to move to q*.",
        )
    )
    step = tm["closed_form_iteration_median_s"]  # the slowest closed-form path
    add(
        Claim(
            "tracking_step_3_2ms",
            "the tracking loop takes 3.2 ms per step (312 Hz)",
            "3.2 ms (Mathematica)",
            f"{tm['dls_controller_step_median_s'] * 1e6:.0f} µs per DLSController step, "
            f"{step * 1e6:.0f} µs via the public kinematics() + dls_step(); "
            f"{fmt(methods['paper']['step_time_median'], scale=1e6)} µs per DLS step in the "
            f"loop; {fmt(methods['qpik']['step_time_median'], scale=1e6)} µs per qpik control "
            "cycle (the online cold-start/tracking controller, its QP included)",
            "median wall time of one step (kinematics, ∇w, solve), Python + numpy",
            Verdict.NOT_CHECKABLE,
            f"Platform-dependent; here a closed-form step allows {1 / step:.0f} Hz and a qpik "
            f"cycle {1 / methods['qpik']['step_time_median']:.0f} Hz, so the paper's feasibility "
            "argument (> 300 Hz) holds here too.",
        )
    )
    g, s = fl["generic"]["total_flops"], fl["structured"]["total_flops"]
    grad_share = fl["generic"]["stages"].get("4 Hessian and ∇w", 0) / g
    add(
        Claim(
            "flops_850",
            "about 850 FLOPs per iteration (DLS + null space, 5-DOF)",
            "~850 FLOPs",
            f"{g} (dense DH) / {s} (structure-exploiting); without ∇w "
            f"{fl['generic']['without_nullspace_flops']} / "
            f"{fl['structured']['without_nullspace_flops']}"
            f"; plus {fl['generic']['sin_cos']} sin/cos",
            "counted by executing one iteration on operation-counting scalars (experiments."
            "flop_count), checked against the library to 1e-15; + − × ÷ √ = 1 FLOP",
            _v(s * (1 - REL_TOL) <= 850 <= g * (1 + REL_TOL)),
            "850 lies between the dense and the structure-exploiting counts; the manipulability "
            f"gradient (kinematic Hessian) is {grad_share:.0%} of the dense count.",
            fl,
        )
    )
    e_abs = st["errors_m"][-1] * 1e3
    add(
        Claim(
            "abstract_1e-3_mm",
            "abstract: initial tracking errors reduced to the order of 10⁻³ mm",
            "~1e-3 mm",
            f"{e_abs:.3f} mm after the static cold start; {e_fus:.3f} mm tracking RMS",
            "same as the 0.1 mm and 0.04 mm rows",
            _v(e_abs < 5e-3),
            "The static iterations stop at the first error below 0.1 mm (here "
            f"{e_abs:.3f} mm), and the noise floor of tracking is 0.03-0.1 mm: the abstract's "
            "order of magnitude contradicts the paper's own 0.04 mm.",
        )
    )
    return claims


PAPER_T3 = {
    1e-4: (12, 0.28, 0.25),
    1e-3: (15, 0.22, 0.12),
    1e-2: (18, 0.18, 0.04),
    1e-1: (35, 0.12, 0.18),
}


def _table3_reason(lam: float, ours: list[tuple[str, int, float, float]]) -> str:
    (_, it_mm, _, _), (_, it_m, _, e_m) = ours
    if lam < 0.1:
        return (
            f"Our iterations ({it_mm} / {it_m}) do not grow with λ as the paper's do: for "
            "λ ≤ 0.01 in either unit λ is small against the singular values of J (tens of mm), "
            "and the peak "
            "speed is set by the noise fed back, not by λ."
        )
    return (
        f"Only λ = 0.1 m slows the iteration ({it_m} iterations, near the paper's 35, which "
        "already exceeds its own 20-iteration cap) but it then lags the trajectory "
        f"({fmt(e_m)} mm error)."
    )


def run(
    out_dir: str | Path,
    quick: bool = False,
    *,
    results: dict[str, Any] | None = None,
    jobs: int = 1,
    backend: str = "loky",
    **_: Any,
) -> dict[str, Any]:
    """The claims (module doc); runs paper_figures and damping_table if ``results`` lacks them."""
    results = dict(results or {})
    for name in ("paper_figures", "damping_table"):
        if name not in results:
            import importlib

            mod = importlib.import_module(f"experiments.{name}")
            results[name] = mod.run(out_dir, quick, jobs=jobs, backend=backend)
    rng = np.random.default_rng(11)
    own = {
        "fk": fk_numbers(),
        "manipulability": manipulability_numbers(results["paper_figures"]["static"], rng),
        "timing": timing_numbers(20 if quick else 200),
        "flops": flop_count.run(),
    }
    claims = build_claims(results, own)
    summary: dict[str, int] = {v.value: 0 for v in Verdict}
    for c in claims:
        summary[c.verdict.value] += 1
    return {
        "claims": {c.id: c.to_dict() for c in claims},
        "claims_summary": summary,
        "claims_inputs": own,
        "figures": [],
    }


if __name__ == "__main__":
    exit_main(run, "claims")
