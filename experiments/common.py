"""Shared helpers of the experiment scripts.

Every experiment module ``experiments.NAME`` has ``run(out_dir, quick, **kw) -> dict`` (a
JSON-ready dict of what it measured, with the figure files it wrote under ``"figures"``) and runs
alone as ``python -m experiments.NAME --out DIR [--quick] [--jobs N] [--backend NAME]``
(:func:`main`).

Parallel work goes through :func:`parallel`, i.e. ``joblib.Parallel`` with a selectable backend:
``loky`` (default, local processes), ``threading``, ``multiprocessing``, ``sequential``, or a
cluster: ``dask`` (connects to ``$DASK_SCHEDULER_ADDRESS`` or starts a local cluster) and ``ray``
(connects to ``$RAY_ADDRESS`` or starts locally), both in the ``qpik[cluster]`` extra
(:mod:`experiments.cluster`, ``docs/cluster.md``).
The same experiment code runs unchanged on any of them.

Units: the API is SI (m, rad, s); figures and tables show mm where the paper does.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from qpik.errors import ConfigError, MissingDependencyError
from qpik.sim.log import SimLog
from qpik.sim.metrics import compute_metrics
from qpik.sim.report import markdown_table  # noqa: F401  (re-exported for the experiments)
from qpik.sim.scenario import Scenario, load_scenario

from .checkpoint import RunInterrupted, run_checkpointed
from .cluster import CLUSTERS, REQUIREMENTS, run_on_cluster

#: the paper's three methods (its Figs. 3-5): Cold-Start, direct LM, joint-space quintic
PAPER_METHODS = ("paper", "lm", "quintic")
#: every method we compare, ours first
ALL_METHODS = ("qpik", "paper", "paper_motion", "lm", "lm_loop", "quintic", "ruckig", "mink")
#: total reach of the paper arm, L1 + L2 + L3 + L4 [m] (a length scale for normalised readings)
PAPER_REACH = 0.135
#: joblib backends accepted by :func:`parallel`
BACKENDS = ("loky", "threading", "multiprocessing", "sequential", "dask", "ray")

#: plot style of each method: (colour, line style, label)
STYLE: dict[str, tuple[str, str, str]] = {
    "qpik": ("black", "-", "qpik (QP, bounded motion cold start)"),
    "paper": ("tab:blue", "-", "paper Cold-Start (static DLS, jump to q*)"),
    "paper_motion": ("tab:cyan", "-.", "paper iterations executed as motion"),
    "paper_measurement": ("tab:purple", ":", "paper Cold-Start, raw measurement feedback"),
    "lm": ("tab:red", "--", "direct LM IK"),
    "lm_loop": ("tab:pink", "--", "LM IK + joint-space P loop"),
    "quintic": ("tab:green", ":", "joint-space quintic"),
    "ruckig": ("tab:olive", ":", "Ruckig (jerk-limited, joint space)"),
    "mink": ("tab:orange", "-.", "mink differential IK"),
}


def style(method: str) -> dict[str, Any]:
    """``plot`` keyword arguments (colour, line style, label) of ``method``."""
    color, ls, label = STYLE.get(method, ("gray", "-", method))
    return {"color": color, "linestyle": ls, "label": label}


# --------------------------------------------------------------------------- scenario
def default_scenario(quick: bool = False, **tables: Any) -> Scenario:
    """The packaged default scenario, with ``tables`` merged in (:meth:`Scenario.replace`).

    ``quick`` shortens the tracking phase to 1 s (CI); everything else is unchanged.
    """
    sc = load_scenario()
    if quick:
        tables = {**tables, "tracking": {**tables.get("tracking", {}), "duration": 1.0}}
    return sc.replace(**tables) if tables else sc


@dataclass(frozen=True)
class MethodRun:
    """One simulated method: its log, or why it did not run (a missing optional dependency)."""

    method: str
    log: SimLog | None
    skipped: str = ""
    wall_time: float = 0.0


def simulate_one(scenario: Scenario, method: str, name: str | None = None) -> MethodRun:
    """Simulate ``method`` on ``scenario``; a missing optional dependency gives a skipped run.

    Any other error propagates: nothing fails silently.
    """
    from baselines import METHODS
    from qpik.sim.simulate import OWN_METHODS, simulate

    t0 = time.perf_counter()
    try:
        log = simulate(scenario, method, methods={**OWN_METHODS, **METHODS})
    except MissingDependencyError as exc:
        return MethodRun(name or method, None, f"skipped: {exc}")
    return MethodRun(name or method, log, "", time.perf_counter() - t0)


def run_methods(
    scenario: Scenario,
    methods: Iterable[str | tuple[str, str, Scenario]],
    *,
    jobs: int = 1,
    backend: str = "loky",
) -> dict[str, MethodRun]:
    """Simulate several methods in parallel.

    ``methods`` holds method names (run on ``scenario``) or ``(name, method, scenario)`` triples
    (a variant under its own name). Returns ``{name: MethodRun}`` in the given order.
    """
    tasks = [(m, m, scenario) if isinstance(m, str) else m for m in methods]
    runs = parallel(
        [(simulate_one, (sc, method, name)) for name, method, sc in tasks], jobs, backend
    )
    return {r.method: r for r in runs}


# --------------------------------------------------------------------------- parallel
def check_backend(backend: str) -> None:
    """Raise before any work if ``backend`` is unknown (``ConfigError``) or its package is
    missing (``MissingDependencyError`` naming what to install)."""
    if backend not in BACKENDS:
        raise ConfigError(f"backend={backend!r} is not supported; choose one of {list(BACKENDS)}")
    modules = {"dask": "dask.distributed", "ray": "ray.util.joblib"}
    if backend in modules:
        try:
            importlib.import_module(modules[backend])
        except ImportError as exc:
            raise MissingDependencyError(
                f"backend={backend!r} needs {REQUIREMENTS[backend]}: pip install 'qpik[cluster]'"
            ) from exc


def parallel(
    tasks: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]],
    jobs: int = 1,
    backend: str = "loky",
    checkpoint: str | Path | None = None,
) -> list[Any]:
    """``[f(*args) for f, args in tasks]`` through ``joblib.Parallel`` (module doc).

    ``jobs = 1`` or one task runs in this process (no worker start-up); ``jobs = -1`` uses every
    core. ``dask`` and ``ray`` always run the tasks on their cluster
    (:func:`experiments.cluster.run_on_cluster`). With ``checkpoint`` (a directory) each
    finished task's result is saved as it lands and a rerun skips the saved tasks
    (:mod:`experiments.checkpoint`); a failed task then raises
    :class:`~experiments.checkpoint.RunInterrupted` saying how to resume.
    """
    if checkpoint is None:
        return _run_tasks(tasks, jobs, backend, _counter(0, len(tasks)))

    def runner(pending: Sequence[Any], on_result: Callable[[int, Any], None]) -> None:
        count = _counter(len(tasks) - len(pending), len(tasks))

        def both(i: int, value: Any) -> None:
            on_result(i, value)
            count(i, value)

        _run_tasks(pending, jobs, backend, both)

    return run_checkpointed(tasks, checkpoint, runner)


def _counter(done: int, total: int) -> Callable[[int, Any], None]:
    """An ``on_result`` reporting ``done/total`` tasks to the active progress
    (:func:`qpik.commands.progress.tasks`)."""
    from qpik.commands import progress

    state = [done]
    progress.tasks(done, total)

    def count(i: int, value: Any) -> None:
        state[0] += 1
        progress.tasks(state[0], total)

    return count


def _indexed(i: int, f: Callable[..., Any], args: tuple[Any, ...]) -> tuple[int, Any]:
    return i, f(*args)


def _run_tasks(
    tasks: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]],
    jobs: int,
    backend: str,
    on_result: Callable[[int, Any], None] | None,
) -> list[Any]:
    """:func:`parallel` without the checkpoint; ``on_result(i, value)`` as each task lands."""
    if backend in CLUSTERS:
        return run_on_cluster(backend, tasks, jobs, *(() if on_result is None else (on_result,)))
    if jobs == 1 or len(tasks) <= 1 or backend == "sequential":
        out = []
        for i, (f, args) in enumerate(tasks):
            out.append(f(*args))
            if on_result is not None:
                on_result(i, out[-1])
        return out
    from qpik._optional import require

    joblib = require("joblib", "experiments", "parallel experiments")
    if on_result is None:
        calls = [joblib.delayed(f)(*a) for f, a in tasks]
        return list(joblib.Parallel(n_jobs=jobs, backend=backend)(calls))
    calls = [joblib.delayed(_indexed)(i, f, a) for i, (f, a) in enumerate(tasks)]
    results: list[Any] = [None] * len(tasks)
    runner = joblib.Parallel(n_jobs=jobs, backend=backend, return_as="generator_unordered")
    for i, value in runner(calls):
        results[i] = value
        on_result(i, value)
    return results


def checkpoint_dir(out_dir: str | Path, name: str) -> Path:
    """The results directory of experiment ``name``'s tasks: ``out_dir/checkpoints/name``."""
    return Path(out_dir) / "checkpoints" / name


# --------------------------------------------------------------------------- metrics
def metrics_dict(log: SimLog, scenario: Scenario) -> dict[str, Any]:
    """docs/design.md §8 metrics of ``log`` as a JSON-ready dict (SI units, see
    :mod:`qpik.sim.metrics`)."""
    m = compute_metrics(
        log,
        scenario.build_robot(),
        sync_tolerance=scenario.metrics.sync_tolerance,
        window_skip=scenario.metrics.window_skip,
    )
    d = m.to_dict()
    d["total_over_limits"] = m.total_over_limits
    return jsonable(d)


def peak_speed(log: SimLog, start: int = 0, stop: int | None = None) -> float:
    """``max_{k,i} |v_cmd,k,i|`` over steps ``start..stop`` [rad/s]."""
    v = log.v_cmd[start:stop]
    return float(np.max(np.abs(v))) if v.size else math.nan


def accelerations(log: SimLog) -> np.ndarray:
    """Commanded joint accelerations ``(v_k − v_{k−1})/dt`` with rest before t = 0, (N, n)."""
    v0 = np.vstack([np.zeros((1, log.v_cmd.shape[1])), log.v_cmd])
    return np.diff(v0, axis=0) / log.dt


# --------------------------------------------------------------------------- IO
def jsonable(x: Any) -> Any:
    """``x`` with numpy types, tuples and non-finite floats made JSON-ready (NaN/inf -> None)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    return x


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON (via :func:`jsonable`)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(jsonable(data), indent=2, ensure_ascii=False) + "\n")
    return p


def save_figure(fig: Any, out_dir: str | Path, name: str) -> str:
    """Save ``fig`` as ``out_dir/name.png`` (120 dpi), close it, return the file name."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fname = f"{name}.png"
    fig.savefig(out / fname, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return fname


def fmt(x: Any, digits: int = 3, scale: float = 1.0) -> str:
    """A number to ``digits`` significant digits after ``scale``; None/NaN as ``-``."""
    if x is None:
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x) * scale if scale != 1.0 else int(x))
    v = float(x) * scale
    if not math.isfinite(v):
        return "-"
    return f"{v:.{digits}g}"


# --------------------------------------------------------------------------- CLI
def add_common_args(parser: argparse.ArgumentParser, default_out: str = "results") -> None:
    """``--out``, ``--quick``, ``--jobs``, ``--backend``."""
    parser.add_argument("--out", default=default_out, help=f"output folder (default {default_out})")
    parser.add_argument("--quick", action="store_true", help="short runs for CI (< 60 s in all)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel workers (-1: every core)")
    parser.add_argument(
        "--backend",
        default="loky",
        choices=BACKENDS,
        help="parallel backend (default loky; dask, ray: docs/cluster.md)",
    )
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress on stderr (default: a bar on a terminal, else start/end lines and a "
        "heartbeat line every 30 s)",
    )


def progress(name: str, quiet: bool) -> Any:
    """The :class:`qpik.commands.progress.Progress` of one experiment run from its command line
    (its tasks as the bar's postfix or in the heartbeat lines)."""
    from qpik.commands.progress import Progress

    return Progress(f"experiments.{name}", 1, quiet=quiet)


def main(run: Callable[..., dict[str, Any]], name: str, argv: Sequence[str] | None = None) -> int:
    """Command line of one experiment: run it, write ``OUT/NAME.json``, print a summary."""
    parser = argparse.ArgumentParser(prog=f"python -m experiments.{name}", description=run.__doc__)
    add_common_args(parser, default_out=f"results/{name}")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    with progress(name, args.quiet) as lines:
        lines.start(name)
        try:
            result = run(Path(args.out), args.quick, jobs=args.jobs, backend=args.backend)
        except RunInterrupted as exc:
            lines.end(name, "failed")
            print(f"{name}: {exc}", file=sys.stderr)
            return 1
        lines.end(name)
    result.setdefault("wall_time_s", time.perf_counter() - t0)
    path = write_json(Path(args.out) / f"{name}.json", result)
    figs = result.get("figures", [])
    print(f"{name}: {time.perf_counter() - t0:.1f} s, {len(figs)} figure(s), data in {path}")
    for line in result.get("summary", []):
        print("  " + line)
    return 0


def exit_main(run: Callable[..., dict[str, Any]], name: str) -> None:
    """``sys.exit(main(run, name))`` for ``if __name__ == "__main__"``.

    ``run`` is taken from the imported ``experiments.NAME``, not from ``__main__``, so that its
    tasks are pickled by reference (and keep their checkpoint keys) however it is started.
    """
    module = importlib.import_module(f"experiments.{name}")
    sys.exit(main(getattr(module, run.__name__), name))
