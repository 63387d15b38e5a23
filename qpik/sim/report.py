"""Writing the outputs of ``qpik reproduce``: ``claims.md``, ``results.json``, ``report.md`` and
the README "Results" section.

``results.json`` itself (its keys, writing and reading) is :mod:`qpik.sim.results_json`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from ..errors import ConfigError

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
        if pf.get("animation"):
            lines += _figure_block([pf["animation"]], "the arm moving (qpik)")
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
            fallback_note(mc.get("summary", {})),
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


def fallback_note(summary: Mapping[str, Any]) -> str:
    """One sentence: how many runs of each method took a fallback (a pooled table's count)."""
    parts = [
        f"{m} {s['fallback_runs']} of {s['runs']}"
        for m, s in summary.items()
        if isinstance(s, Mapping) and "fallback_runs" in s
    ]
    if not parts:
        return ""
    return (
        "Runs that took a fallback (the cold start's joint-space move when the line is "
        "infeasible, or a step whose QP fell back): " + ", ".join(parts) + ". Their figures are "
        "in rows of their own; the other rows are the line moves."
    )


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
        "`qpik reproduce --jobs N --backend NAME` (or "
        "`python -m experiments.monte_carlo --n 1000 --backend dask`) runs the same code on "
        "local processes (`loky`, default), threads, or a cluster: `dask` (set "
        "`DASK_SCHEDULER_ADDRESS`) or `ray` (set `RAY_ADDRESS`), both in `qpik[cluster]`; "
        "see [docs/cluster.md](docs/cluster.md).",
        "",
    ]
    timing = results.get("timing_vs_toppra")
    if isinstance(timing, Mapping) and "markdown" in timing:
        lines += [
            "### The cold start's timing against toppra",
            "",
            "The straight-line move's joint path timed by qpik (planned) and executed by "
            "`qpik.motion.ColdStart` from a hand-written loop, against toppra's time-optimal "
            "duration of the same path under the same limits (`experiments/timing_vs_toppra.py`;"
            " the default move and seeded random homes, median / max):",
            "",
            str(timing["markdown"]),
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
