"""``results.json``, the machine-readable output of ``qpik reproduce``: its keys, writing, reading.

Every key is documented in :data:`RESULTS_KEYS` (``<name>`` stands for any key of a mapping,
e.g. a method name); ``docs/results.md`` is generated from it by :func:`results_keys_markdown`
and a test checks both that every key of a real run is documented and that the page is current.
All numbers are SI (m, rad, s, m³) unless the key says otherwise (``_mm``, ``_ms``...).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError

#: every key of results.json, as a dotted path (``<name>``: any key of that mapping)
RESULTS_KEYS: dict[str, str] = {
    "meta": "How the run was made.",
    "meta.qpik_version": "qpik version.",
    "meta.quick": "True for `--quick` (CI) runs: shorter tracking, fewer repetitions and poses.",
    "meta.jobs": "Parallel workers (`--jobs`).",
    "meta.backend": "Parallel backend (`--backend`; dask and ray: docs/cluster.md).",
    "meta.started": "UTC start time, ISO 8601.",
    "meta.wall_time_s": "Wall time of the whole run [s].",
    "meta.python": "Python version.",
    "meta.platform": "Platform string of the machine.",
    "meta.cpu_count": "Logical CPUs of the machine.",
    "experiments": "One entry per experiment, in run order.",
    "experiments.<name>": "Outcome of one experiment.",
    "experiments.<name>.status": "`ok`, `skipped` (module or optional dependency missing) or "
    "`failed` (the error is in `note`).",
    "experiments.<name>.wall_time_s": "Wall time of the experiment [s].",
    "experiments.<name>.note": "Why it was skipped or how it failed (empty when ok).",
    "experiments.<name>.figures": "PNG files it wrote, relative to the output folder.",
    "methods": "docs/design.md §8 metrics of every method on the figure scenario (default "
    "scenario, tracking one 5 s period; 1 s with --quick), keyed by method name; see "
    "qpik.sim.metrics.",
    "methods.<name>": "qpik.sim.metrics.Metrics.to_dict() of one method (SI units: rad, rad/s, "
    "rad/s², rad/s³, m, m³, s), plus `total_over_limits`.",
    "headline": "The README's headline table: rows of methods x selected metrics.",
    "headline.columns": "Column labels with units.",
    "headline.rows": "One list per method: method name, then one value per column (display units).",
    "claims": "One entry per claim of the paper (claims.md), see qpik.sim.report.Claim.",
    "claims.<name>": "A claim: id, claim, paper, measured, interpretation, verdict "
    "(`holds` / `does not hold` / `not checkable`), reason, data (the numbers behind it, SI).",
    "claims_summary": "Number of claims per verdict.",
    "paper_figures": "Output of experiments.paper_figures (Figs. 3-9).",
    "paper_figures.scenario": "The figure scenario: dt, gain, noise, lag, estimator, limits, "
    "trajectory, q_home.",
    "paper_figures.methods": "Same as top-level `methods`.",
    "paper_figures.key_numbers": "Per method: first-step speed and Δq, tracking-phase peaks "
    "(speed, acceleration), max line deviation over the transition, w at home/handover, w range in "
    "tracking (SI).",
    "paper_figures.static": "The paper's static iterations under readings of λ and k (si, "
    "no_nullspace, normalised, normalised_20, mm): errors, w per iteration, q*.",
    "paper_figures.skipped": "Methods that did not run, with the reason (missing optional "
    "dependency).",
    "paper_figures.wall_time_per_method_s": "Wall time of each simulated method [s].",
    "paper_figures.figures": "fig3_paper.png ... fig9_all.png.",
    "paper_figures.animation": "motion_qpik.gif: the arm moving in the qpik run (GIF, "
    "qpik.viz.animate_log), or null when that run is missing.",
    "damping_table": "Output of experiments.damping_table (Table 3).",
    "damping_table.lambdas": "λ values of Table 3 (unit per reading).",
    "damping_table.readings": "The λ unit readings: `mm` (λ·1e-3 m) and `m` (λ m).",
    "damping_table.iteration_cap": "Iteration cap of the static cold start in this table.",
    "damping_table.tracking_duration_s": "Tracking duration of each row [s].",
    "damping_table.window_skip_s": "Steady-state window starts this long after the handover [s].",
    "damping_table.rows": "Per reading, one row per λ: iterations, final error, the paper's "
    "values, and for each feedback (`measurement`, `fusion`) initial/peak speed, peak "
    "acceleration, steady RMS/max error, acceleration RMS, over-limit samples.",
    "damping_table.markdown": "Table 3 as markdown (ours beside the paper's).",
    "damping_table.figures": "table3_damping.png.",
    "qp_vs_closed_form": "Output of experiments.qp_vs_closed_form.",
    "qp_vs_closed_form.equivalence": "Max/median |v_qp − v_dls| per solver with no bound active.",
    "qp_vs_closed_form.violation": "Closed form vs weighted/strict QP from q_home without a cold "
    "start: docs/design.md §8 metrics of each.",
    "qp_vs_closed_form.priority": "Weighted vs strict priority on random bound-active states: "
    "task residuals and secondary distances.",
    "qp_vs_closed_form.step_time": "Interleaved step times per controller: median, p99 [s], "
    "ratio to the closed form.",
    "qp_vs_closed_form.figures": "qp_vs_closed_form.png.",
    "qp_vs_closed_form.markdown": "The four parts as markdown tables.",
    "monte_carlo": "Output of experiments.monte_carlo.",
    "monte_carlo.n": "Number of random home poses.",
    "monte_carlo.seed": "Seed of the poses (np.random.default_rng).",
    "monte_carlo.home_range_rad": "q_home ~ U(±home_range)^5 [rad].",
    "monte_carlo.tracking_s": "Tracking after the handover in each run [s].",
    "monte_carlo.time_cap_s": "Hard cap of the motion cold start [s].",
    "monte_carlo.methods": "Methods run.",
    "monte_carlo.summary": "Per method: success rate, sync rate, distributions (median, p90, "
    "max) of peak speed/acceleration/line deviation, violation shares, over every run; "
    "`fallback_runs` (runs that took a fallback: the joint-space move of an infeasible line, or "
    "a step whose QP fell back), `fallback_kinds` (`joint_space`, `solver`: runs of each), and "
    "the same statistics apart over `line_moves` and `with_fallback` (null when none).",
    "monte_carlo.runs": "Every (pose, method) run: q_home, distance, peaks, deviations, counts, "
    "`fallback` (the fallbacks it took: `joint_space`, `solver`).",
    "monte_carlo.markdown": "Summary table as markdown: one row per method over its line moves, "
    "a row apart for its runs with a fallback.",
    "monte_carlo.figures": "monte_carlo.png.",
    "timing_vs_toppra": "Output of experiments.timing_vs_toppra: the straight-line cold start "
    "against toppra on the same joint path and limits (paper arm and Panda, the default move "
    "and 20 seeded random homes; `--quick`: one random home, the default move executed only).",
    "timing_vs_toppra.default_move": "The paper arm's default move: planned durations "
    "(`time_optimal_s`, `time_optimal_jerk_s`, `toppra_s` [s]) and their ratios, dense peak "
    "ratios to the limits, wall times per plan [s], and `executed`: the ColdStart move driven by "
    "a hand-written loop (status, `planned_s`, `handover_s`, `sync_s` [s], `line_deviation_m`, "
    "`violations` per quantity, `handover_dv_ratio` = max |Δv| / (a_max dt), `step_median_s`, "
    "`fallback` (`joint_space_min_jerk` for an infeasible line, else empty), "
    "`solver_fallback_steps`; "
    "the controller's default box: the jerk bound on, both arms declare `j_max`), "
    "`executed_jerk_off` (the same with `use_jerk` false); `ratio_sync`, `ratio_sync_jerk_off` "
    "= their sync_s / toppra_s.",
    "timing_vs_toppra.summary": "Text lines: the default move and the markdown tables.",
    "timing_vs_toppra.per_arm": "Per arm: feasible lines, `ratio` and `ratio_jerk` (planned / "
    "toppra, median and max), dense peaks, median wall times [s], and `executed`, "
    "`executed_jerk_off` (cases, converged, `ratio_sync` median and max, `line_deviation_max_m`, "
    "`handover_dv_ratio_max`, summed `violations`, `solver_fallback_steps`, `step_median_s`, "
    "`synchronised`: runs within 0.1 mm at the end) "
    "over the feasible lines, and `executed_fallback`, `executed_jerk_off_fallback`: the same "
    "(without `ratio_sync`) over the homes whose line is infeasible (the joint-space fallback).",
    "timing_vs_toppra.cases": "Per arm, every home: the fields of `default_move` (an infeasible "
    "line: `feasible` false, and its executed moves when executed).",
    "timing_vs_toppra.markdown": "The planned and the executed tables as markdown.",
    "timing_vs_toppra.figures": "timing_vs_toppra.png (phase plane of the default move, ratios).",
    "claims_inputs": "Numbers the claims experiment computed itself.",
    "claims_inputs.fk": "FK of q_home (Table 1, 0.5 rad on 5 joints and the 4-entry reading), "
    "the paper's point, its distance from the base, the reach.",
    "claims_inputs.manipulability": "w at q_home, after the static cold start, the workspace "
    "maximum and the maximum over the self-motion at the trajectory start, under each reading.",
    "claims_inputs.timing": "Median wall times of the static cold start (to ε and 20 "
    "iterations) and the closed-form step [s].",
    "claims_inputs.flops": "experiments.flop_count: FLOPs per stage of one iteration, "
    "generic and structured.",
    "mujoco_plant": "Output of experiments.mujoco_plant (owned by its author), when it ran.",
    "panda_limits": "Output of experiments.panda_limits (owned by its author), when it ran.",
}


def _key_pattern(path: str) -> re.Pattern[str]:
    return re.compile("^" + re.escape(path).replace(re.escape("<name>"), "[^.]+") + "$")


_PATTERNS = [(_key_pattern(k), k) for k in RESULTS_KEYS]


def undocumented_keys(results: Mapping[str, Any], depth: int = 3) -> list[str]:
    """Dotted key paths of ``results`` (to ``depth`` levels) not covered by
    :data:`RESULTS_KEYS`. Keys under a documented leaf (a path with no documented children)
    are covered by it; foreign experiments (``mujoco_plant``, ``panda_limits``) are checked at
    the top level only."""
    missing: list[str] = []
    documented = set(RESULTS_KEYS)

    def has_children(doc: str) -> bool:
        return any(k.startswith(doc + ".") for k in documented)

    def walk(obj: Any, prefix: str, level: int) -> None:
        if not isinstance(obj, Mapping) or level > depth:
            return
        for key, value in obj.items():
            path = f"{prefix}.{key}" if prefix else str(key)
            doc = next((d for p, d in _PATTERNS if p.match(path)), None)
            if doc is None:
                missing.append(path)
                continue
            if has_children(doc):
                walk(value, path, level + 1)

    walk(results, "", 1)
    return missing


def results_keys_markdown() -> str:
    """The body of ``docs/results.md``: every documented key of ``results.json``."""
    lines = [
        "# results.json",
        "",
        "Written by `qpik reproduce` into its output folder (default `results/`). Generated from",
        "`qpik.sim.results_json.RESULTS_KEYS`; do not edit by hand, regenerate it with"
        "`python scripts/update_readme_results.py --docs`.",
        "Numbers are SI (m, rad, s, m³) unless a key or a label says otherwise. `<name>` stands",
        "for any key of that mapping (a method or experiment name).",
        "",
        "| key | meaning |",
        "| --- | --- |",
    ]
    lines += [f"| `{k}` | {v} |" for k, v in RESULTS_KEYS.items()]
    return "\n".join(lines) + "\n"


def write_results(path: str | Path, results: Mapping[str, Any]) -> Path:
    """Write ``results.json`` (indented, UTF-8; NaN/inf become null)."""
    p = Path(path)
    p.write_text(json.dumps(_jsonable(results), indent=1, ensure_ascii=False) + "\n")
    return p


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, Enum):
        return x.value
    return x


def load_results(path: str | Path) -> dict[str, Any]:
    """Read a ``results.json`` (``ConfigError`` if missing or malformed)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"results file {str(p)!r} does not exist; run `qpik reproduce` first")
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}: malformed JSON: {exc}") from exc
