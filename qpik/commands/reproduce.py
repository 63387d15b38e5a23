"""``qpik reproduce``: every experiment of ``experiments/`` on the default scenario.

Runs, in order (with progress on stderr: a bar on a terminal, else a line per experiment and a
heartbeat, :class:`~qpik.commands.progress.Progress`): ``paper_figures`` (Figs. 3-9),
``damping_table`` (Table 3), ``qp_vs_closed_form``, ``monte_carlo``, ``mujoco_plant`` and
``panda_limits`` (when present), ``timing_vs_toppra`` (the cold start's line timing and its
executed move against toppra) and ``claims``; then writes into ``--out`` (default
``results/``) the figures, ``results.json`` (keys in ``docs/results.md``), ``claims.md`` and
``report.md``. An experiment whose module or optional dependency is missing is *skipped* with
a note in ``report.md`` and ``results.json``; one that raises is recorded as *failed* and the
command exits with status 1 after writing everything else. Nothing is skipped silently.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib
import inspect
import os
import platform
import sys
import time
import traceback
from pathlib import Path
from typing import Any, TextIO

from .progress import HEARTBEAT, Progress
from .registry import command

#: experiment modules in run order; ``claims`` last (it reads the others' results)
EXPERIMENTS = (
    "paper_figures",
    "damping_table",
    "qp_vs_closed_form",
    "monte_carlo",
    "mujoco_plant",
    "panda_limits",
    "timing_vs_toppra",
    "claims",
)
#: results of these are stored at the top level of results.json (their keys are spread)
SPREAD = ("claims",)


def _add(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        default="results",
        metavar="DIR",
        help="output folder (default: results); a rerun into the same folder with the same "
        "code resumes the experiments' checkpointed tasks (DIR/checkpoints)",
    )
    parser.add_argument(
        "--quick", action="store_true", help="short runs (CI), under 60 s (default: full runs)"
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        metavar="N",
        help="parallel workers (default: every core, here %(default)s; 1 = in this process)",
    )
    parser.add_argument(
        "--backend",
        default="loky",
        metavar="NAME",
        help="parallel backend: loky, threading, multiprocessing, sequential, dask, ray "
        "(default: loky)",
    )
    parser.add_argument(
        "--only",
        action="append",
        metavar="NAME",
        choices=EXPERIMENTS,
        help="run only this experiment, one of: "
        + ", ".join(EXPERIMENTS)
        + " (repeatable; default: all of them; claims needs paper_figures and damping_table)",
    )
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress output (default: on stderr, a bar on a terminal, else one line as "
        f"each experiment starts and ends and a heartbeat line every {HEARTBEAT:.0f} s)",
    )


def _call(mod: Any, out: Path, quick: bool, **kw: Any) -> dict[str, Any]:
    """``mod.run(out, quick, **kw)`` passing only the keywords ``run`` accepts."""
    sig = inspect.signature(mod.run)
    takes_any = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    kw = {k: v for k, v in kw.items() if takes_any or k in sig.parameters}
    result = mod.run(out, quick, **kw)
    return dict(result) if isinstance(result, dict) else {"value": result}


def _relative_figures(result: dict[str, Any], out: Path) -> list[str]:
    figs = []
    for f in result.get("figures", []) or []:
        p = Path(f)
        if p.is_absolute():
            try:
                p = p.relative_to(out.resolve())
            except ValueError:
                pass
        figs.append(str(p))
    return figs


def _failed(entry: dict[str, Any], name: str, exc: Exception, t0: float) -> dict[str, Any]:
    from experiments.checkpoint import RunInterrupted

    # an interrupted checkpointed run says in one line what was saved and how to resume
    detail = str(exc) if isinstance(exc, RunInterrupted) else traceback.format_exc()
    print(f"qpik reproduce: experiment {name} failed:\n{detail}", file=sys.stderr)
    entry.update(
        status="failed", note=f"{type(exc).__name__}: {exc}", wall_time_s=time.perf_counter() - t0
    )
    return entry


def run_experiment(
    name: str, out: Path, quick: bool, results: dict[str, Any], jobs: int, backend: str
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Run one experiment; returns ``(status entry, result or None)``."""
    from ..errors import MissingDependencyError

    t0 = time.perf_counter()
    entry: dict[str, Any] = {"status": "ok", "wall_time_s": 0.0, "note": "", "figures": []}
    try:
        mod = importlib.import_module(f"experiments.{name}")
    except ModuleNotFoundError as exc:
        if exc.name in (f"experiments.{name}", "experiments"):
            entry.update(status="skipped", note=f"module experiments.{name} is not present")
            return entry, None
        entry.update(status="skipped", note=f"needs {exc.name!r} (not installed): {exc}")
        return entry, None
    except Exception as exc:  # a broken module is a failure, not a skip
        return _failed(entry, name, exc, t0), None
    try:
        result = _call(mod, out, quick, jobs=jobs, backend=backend, results=results)
    except MissingDependencyError as exc:
        entry.update(status="skipped", note=str(exc), wall_time_s=time.perf_counter() - t0)
        return entry, None
    except Exception as exc:
        return _failed(entry, name, exc, t0), None
    entry["wall_time_s"] = time.perf_counter() - t0
    entry["figures"] = _relative_figures(result, out)
    result["figures"] = entry["figures"]
    return entry, result


def reproduce(
    out: str | Path,
    *,
    quick: bool = False,
    jobs: int = 1,
    backend: str = "loky",
    only: list[str] | None = None,
    quiet: bool = True,
    stream: TextIO | None = None,
) -> dict[str, Any]:
    """Run the experiments and write every output file; returns the results dict.

    Progress (:class:`~qpik.commands.progress.Progress`) goes to ``stream`` (default stderr)
    unless ``quiet``: a bar on a terminal, else a line as each experiment starts and ends and a
    heartbeat line while one runs.
    """
    from .._optional import require

    require("tqdm", "experiments", "qpik reproduce")
    require("joblib", "experiments", "qpik reproduce")
    require("matplotlib", "plots", "qpik reproduce")
    from experiments.common import check_backend

    from .. import __version__
    from ..errors import InvalidInputError
    from ..sim import report, results_json

    check_backend(backend)
    if jobs == 0 or jobs < -1:
        raise InvalidInputError(f"jobs={jobs!r} must be >= 1, or -1 for every core")
    out = _output_dir(Path(out))
    t0 = time.perf_counter()
    names = [n for n in EXPERIMENTS if only is None or n in only]
    results: dict[str, Any] = {
        "meta": {
            "qpik_version": __version__,
            "quick": quick,
            "jobs": jobs,
            "backend": backend,
            "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "wall_time_s": None,
            "python": platform.python_version(),
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
        },
        "experiments": {},
    }
    with Progress("qpik reproduce", len(names), quiet=quiet, stream=stream) as progress:
        for name in names:
            progress.start(name)
            entry, result = run_experiment(name, out, quick, results, jobs, backend)
            progress.end(name, entry["status"])
            results["experiments"][name] = entry
            if result is None:
                continue
            if name in SPREAD:
                result.pop("figures", None)
                results.update(result)
            else:
                results[name] = result
            if name == "paper_figures":
                results["methods"] = result["methods"]
                results["headline"] = report.headline(result["methods"])
    results["meta"]["wall_time_s"] = time.perf_counter() - t0
    results_json.write_results(out / "results.json", results)
    claims = list(results.get("claims", {}).values())
    report.write_claims(out / "claims.md", claims, _claims_meta(results))
    (out / "report.md").write_text(report.report_markdown(results))
    return results


def _output_dir(out: Path) -> Path:
    """Create ``out`` (and its parents); an :class:`InvalidInputError` if it cannot be."""
    from ..errors import InvalidInputError

    blocker = next((p for p in (out, *out.parents) if p.exists()), None)
    if blocker is not None and not blocker.is_dir():
        what = "is an existing file" if blocker == out else f"is under {str(blocker)!r}, a file"
        raise InvalidInputError(f"output folder {str(out)!r} {what}, not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidInputError(
            f"output folder {str(out)!r} cannot be created: {exc.strerror}"
        ) from None
    return out


def _claims_meta(results: dict[str, Any]) -> str:
    s = results.get("claims_summary", {})
    kind = "quick" if results["meta"]["quick"] else "full"
    counts = ", ".join(f"{k}: {v}" for k, v in s.items())
    return f"From a {kind} run of `qpik reproduce` ({results['meta']['started']}). {counts}."


@command("reproduce", "run every experiment of the paper reproduction and write the report")(_add)
def run(args: argparse.Namespace) -> int:
    from ..sim import report

    quiet = args.quiet
    res = reproduce(
        args.out,
        quick=args.quick,
        jobs=args.jobs,
        backend=args.backend,
        only=args.only,
        quiet=quiet,
    )
    out = Path(args.out)
    if "headline" in res:
        print(report.headline_markdown(res["headline"]))
        print()
    for name, e in res["experiments"].items():
        note = f" ({e['note']})" if e["note"] else ""
        print(f"{name}: {e['status']}, {e['wall_time_s']:.1f} s{note}")
    s = res.get("claims_summary")
    if s:
        print("claims: " + ", ".join(f"{k} {v}" for k, v in s.items()))
    print(
        f"wall time {res['meta']['wall_time_s']:.1f} s; wrote {out / 'report.md'}, "
        f"{out / 'claims.md'}, {out / 'results.json'}"
    )
    failed = [n for n, e in res["experiments"].items() if e["status"] == "failed"]
    return 1 if failed else 0
