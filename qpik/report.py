"""Writing the outputs of ``qpik reproduce``: ``claims.md``, ``results.json``, ``report.md`` and
the README "Results" section.

``results.json`` is documented key by key in :data:`RESULTS_KEYS` (``<name>`` stands for any
key of a mapping, e.g. a method name); ``docs/results.md`` is generated from it by
:func:`results_keys_markdown` and a test checks both that every key of a real run is documented
and that the page is current. All numbers in ``results.json`` are SI (m, rad, s, m³) unless the
key says otherwise (``_mm``, ``_ms``...).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError

README_START = "<!-- results:start -->"
README_END = "<!-- results:end -->"


class Verdict(Enum):
    """Outcome of checking one claim of the paper."""

    HOLDS = "holds"
    DOES_NOT_HOLD = "does not hold"
    NOT_CHECKABLE = "not checkable"


@dataclass(frozen=True)
class Claim:
    """One row of ``claims.md``.

    ``paper`` and ``measured`` are human-readable values with units; ``interpretation`` says
    how the unstated parts were read (units, gains, dt, plane, λ units); ``reason`` is one
    sentence. ``data`` holds the numbers behind the row (SI) for ``results.json``.
    """

    id: str
    claim: str
    paper: str
    measured: str
    interpretation: str
    verdict: Verdict
    reason: str
    data: Mapping[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``verdict`` as its string)."""
        d = asdict(self)
        d["verdict"] = self.verdict.value
        d["data"] = dict(self.data or {})
        return d


#: every key of results.json, as a dotted path (``<name>``: any key of that mapping)
RESULTS_KEYS: dict[str, str] = {
    "meta": "How the run was made.",
    "meta.qpik_version": "qpik version.",
    "meta.quick": "True for `--quick` (CI) runs: shorter tracking, fewer repetitions and poses.",
    "meta.jobs": "Parallel workers (`--jobs`).",
    "meta.backend": "joblib backend (`--backend`).",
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
    "methods": "DESIGN §8 metrics of every method on the figure scenario (default scenario, "
    "tracking one 5 s period; 1 s with --quick), keyed by method name; see qpik.metrics.",
    "methods.<name>": "qpik.metrics.Metrics.to_dict() of one method (SI units: rad, rad/s, "
    "rad/s², rad/s³, m, m³, s), plus `total_over_limits`.",
    "headline": "The README's headline table: rows of methods x selected metrics.",
    "headline.columns": "Column labels with units.",
    "headline.rows": "One list per method: method name, then one value per column (display units).",
    "claims": "One entry per claim of the paper (claims.md), see qpik.report.Claim.",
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
    "start: DESIGN §8 metrics of each.",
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
    "max) of peak speed/acceleration/line deviation, violation shares.",
    "monte_carlo.runs": "Every (pose, method) run: q_home, distance, peaks, deviations, counts.",
    "monte_carlo.markdown": "Summary table as markdown.",
    "monte_carlo.figures": "monte_carlo.png.",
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
        "`qpik.report.RESULTS_KEYS`; do not edit by hand, regenerate it with"
        "`python scripts/update_readme_results.py --docs`.",
        "Numbers are SI (m, rad, s, m³) unless a key or a label says otherwise. `<name>` stands",
        "for any key of that mapping (a method or experiment name).",
        "",
        "| key | meaning |",
        "| --- | --- |",
    ]
    lines += [f"| `{k}` | {v} |" for k, v in RESULTS_KEYS.items()]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- tables
def _cell(x: Any) -> str:
    return str(x).replace("|", "\\|").replace("\n", " ")


def markdown_table(header: Sequence[Any], rows: Iterable[Sequence[Any]]) -> str:
    """A GitHub markdown table (``|`` in cells escaped)."""
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |"]
    lines.append("| " + " | ".join("---" for _ in header) + " |")
    lines += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def claims_markdown(claims: Sequence[Mapping[str, Any]]) -> str:
    """The claims table (dicts as from :meth:`Claim.to_dict`)."""
    return markdown_table(
        ["claim", "paper", "measured (ours)", "interpretation", "verdict", "reason"],
        [
            [
                c["claim"],
                c["paper"],
                c["measured"],
                c["interpretation"],
                f"**{c['verdict']}**",
                c["reason"],
            ]
            for c in claims
        ],
    )


#: one line per method of the headline table
METHOD_NOTES = {
    "qpik": "ours: bounded motion cold start along the straight line (QP with task scaling), "
    "then QP tracking of the ramped-in trajectory",
    "paper": "the paper: static DLS cold start, commanded position jumps to q* in one step, "
    "DLS tracking (no bounds, no ramp)",
    "paper_motion": "the paper's iterations executed one per control step",
    "paper_measurement": "`paper` fed back the raw noisy measurement (no fusion estimate)",
    "lm": "direct Levenberg-Marquardt IK every step from q_home (no cold start)",
    "lm_loop": "LM IK + first-order joint-space loop (K_q = 10 /s)",
    "quintic": "joint-space quintic to q* within the limits, then QP tracking",
    "ruckig": "Ruckig time-optimal jerk-limited joint motion to q*, then QP tracking",
    "mink": "mink differential IK toward the start (velocity limits only), then QP tracking",
    "qpik_no_nullspace": "`qpik` with the cold-start null-space gain set to 0",
}


def methods_markdown(names: Iterable[str]) -> str:
    """A bullet list explaining the method names."""
    return "\n".join(f"- `{n}`: {METHOD_NOTES.get(n, '')}" for n in names)


#: headline columns: (label, metric key, scale, digits)
HEADLINE = (
    ("peak |q̇| cmd [rad/s]", "peak_speed_cmd", 1.0),
    ("peak |q̈| cmd [rad/s²]", "peak_accel_cmd", 1.0),
    ("samples over v/a limits", "over_va", 1.0),
    ("max line deviation [mm]", "max_path_deviation", 1e3),
    ("handover time [s]", "handover_time", 1.0),
    ("handover Δv [rad/s]", "handover_velocity_jump", 1.0),
    ("sync time [s]", "sync_time", 1.0),
    ("tracking RMS true [mm]", "tracking_rms_true", 1e3),
    ("w min tracking [cm³]", "w_min_tracking", 1e6),
    ("step time median [µs]", "step_time_median", 1e6),
)


def _num(x: Any, scale: float = 1.0, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, int):
        return str(x)
    v = float(x) * scale
    if not math.isfinite(v):
        return "-"
    return f"{v:.{digits}g}"


def headline(methods: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """``{"columns": [...], "rows": [[method, values...], ...]}`` from per-method metrics."""
    rows = []
    for name, m in methods.items():
        o = m.get("over_limits", {})
        vals = dict(m)
        vals["over_va"] = int(o.get("velocity_commanded", 0) + o.get("acceleration_commanded", 0))
        rows.append([name] + [_num(vals.get(key), scale) for _, key, scale in HEADLINE])
    return {"columns": [label for label, _, _ in HEADLINE], "rows": rows}


def headline_markdown(table: Mapping[str, Any]) -> str:
    """The headline table as markdown."""
    return markdown_table(["method", *table["columns"]], table["rows"])


# ----------------------------------------------------------------------------- files
def write_claims(path: str | Path, claims: Sequence[Mapping[str, Any]], meta: str = "") -> Path:
    """Write ``claims.md``."""
    p = Path(path)
    head = "# The paper's claims, measured\n\n"
    head += (
        "Each row: the paper's value, ours, the interpretation used for what the paper leaves "
        "unstated, and the verdict with its reason. The paper's numbers are hypotheses.\n\n"
    )
    if meta:
        head += meta + "\n\n"
    p.write_text(head + claims_markdown(claims) + "\n")
    return p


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


def _figure_block(files: Sequence[str], title: str) -> list[str]:
    out = [f"### {title}", ""]
    out += [f"![{f}]({f})" for f in files]
    return [*out, ""]


def report_markdown(results: Mapping[str, Any]) -> str:
    """``report.md``: one page with the headline table, the claims, every figure and table."""
    meta = results.get("meta", {})
    lines = [
        "# qpik reproduce: the Cold-Start paper, measured",
        "",
        f"qpik {meta.get('qpik_version', '?')}, {'quick' if meta.get('quick') else 'full'} run, "
        f"{_num(meta.get('wall_time_s'))} s on {meta.get('cpu_count', '?')} CPUs "
        f"({meta.get('platform', '?')}), started {meta.get('started', '?')}.",
        "",
        "Scenario: the packaged default (`qpik/data/default.toml`): Table 1 arm, q_home = 0.5 rad "
        "on all 5 joints, ellipse 20 x 10 mm in the plane z = 60 mm from (70, 30, 60) mm, "
        "period 5 s, dt = 1 ms, T_d = 5 ms lag, σ = 0.5 mm noise, K = 50 /s, limits "
        "|q̇| ≤ 1 rad/s, |q̈| ≤ 10 rad/s², |q⃛| ≤ 1000 rad/s³ (ours: the paper states none).",
        "",
        "## Experiments",
        "",
    ]
    rows = [
        [name, e.get("status"), _num(e.get("wall_time_s")), e.get("note", "")]
        for name, e in results.get("experiments", {}).items()
    ]
    lines += [markdown_table(["experiment", "status", "wall time [s]", "note"], rows), ""]
    if "headline" in results:
        names = [r[0] for r in results["headline"]["rows"]]
        lines += ["## Headline: methods x metrics", "", headline_markdown(results["headline"]), ""]
        lines += [methods_markdown(names), ""]
    if "claims" in results:
        lines += ["## Claims", "", claims_markdown(list(results["claims"].values())), ""]
    pf = results.get("paper_figures")
    if pf:
        lines += ["## Paper figures", ""]
        figs = pf.get("figures", [])
        lines += _figure_block([f for f in figs if f.endswith("_paper.png")], "the paper's methods")
        lines += _figure_block(
            [f for f in figs if f.endswith("_all.png")], "with qpik and baselines"
        )
    dt = results.get("damping_table")
    if dt:
        lines += ["## Table 3 (damping λ)", "", dt["markdown"], ""]
        lines += [f"![{f}]({f})" for f in dt.get("figures", [])] + [""]
    qc = results.get("qp_vs_closed_form")
    if qc:
        lines += ["## QP vs closed form", ""]
        for part, title in (
            ("equivalence", "Equivalence with no bound active"),
            ("violation", "From q_home without a cold start (limits: 1 rad/s, 10 rad/s²)"),
            ("priority", "Weighted vs strict priority (bound-active states)"),
            ("step_time", "Step time per solver (interleaved medians)"),
        ):
            lines += [f"### {title}", "", qc["markdown"][part], ""]
        lines += [f"![{f}]({f})" for f in qc.get("figures", [])] + [""]
    mc = results.get("monte_carlo")
    if mc:
        lines += [
            f"## Monte Carlo ({mc['n']} random home poses, seed {mc['seed']})",
            "",
            mc["markdown"],
            "",
        ]
        lines += [f"![{f}]({f})" for f in mc.get("figures", [])] + [""]
    for other in ("mujoco_plant", "panda_limits"):
        d = results.get(other)
        if d:
            lines += [f"## {other}", ""]
            if isinstance(d.get("markdown"), str):
                lines += [d["markdown"], ""]
            lines += [f"![{f}]({f})" for f in d.get("figures", [])] + [""]
    return "\n".join(lines)


def readme_section(results: Mapping[str, Any]) -> str:
    """The text between the README's results markers (generated, not typed)."""
    meta = results.get("meta", {})
    kind = "quick" if meta.get("quick") else "full"
    lines = [
        "",
        f"Generated from `results.json` of a {kind} `qpik reproduce` run "
        f"({_num(meta.get('wall_time_s'))} s, {meta.get('cpu_count', '?')} CPUs, "
        f"{meta.get('started', '?')}) by `python scripts/update_readme_results.py`; "
        "see `results/report.md` for every figure and table.",
        "",
    ]
    if "headline" in results:
        lines += [
            "### Methods x metrics (default scenario)",
            "",
            headline_markdown(results["headline"]),
            "",
            methods_markdown(r[0] for r in results["headline"]["rows"]),
            "",
        ]
    lines += [
        "Every experiment uses joblib: `qpik reproduce --jobs N --backend NAME` (or "
        "`python -m experiments.monte_carlo --n 1000 --backend dask`) runs the same code on "
        "local processes (`loky`, default), threads, or a cluster: `dask` (set "
        "`DASK_SCHEDULER_ADDRESS`, needs `dask[distributed]`) or `ray` (set `RAY_ADDRESS`).",
        "",
    ]
    if "claims" in results:
        s = results.get("claims_summary", {})
        lines += [
            "### The paper's claims",
            "",
            ", ".join(f"{k}: {v}" for k, v in s.items()),
            "",
            claims_markdown(list(results["claims"].values())),
            "",
        ]
    return "\n".join(lines)


def update_readme(readme: str | Path, results: Mapping[str, Any]) -> bool:
    """Replace the text between :data:`README_START` and :data:`README_END` in ``readme``.

    Returns True if the file changed. Raises :class:`ConfigError` if the markers are missing.
    """
    p = Path(readme)
    text = p.read_text()
    i, j = text.find(README_START), text.find(README_END)
    if i < 0 or j < i:
        raise ConfigError(
            f"{p}: needs the markers {README_START!r} and {README_END!r} (in that order)"
        )
    new = text[: i + len(README_START)] + "\n" + readme_section(results) + "\n" + text[j:]
    if new == text:
        return False
    p.write_text(new)
    return True
