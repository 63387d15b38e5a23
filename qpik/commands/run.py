"""``qpik run``: run a scenario (TOML) and print its metrics as a table or JSON."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .._resources import PACKAGE_PREFIX, shipped
from ..errors import ConfigError, QPIKError
from ..sim.metrics import compute_metrics, format_table
from ..sim.scenario import Scenario, default_scenario_path, load_scenario
from ..sim.simulate import simulate
from .methods import available_methods, method_registry
from .progress import HEARTBEAT, Progress
from .registry import command

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot


def _add(parser: argparse.ArgumentParser) -> None:
    default = PACKAGE_PREFIX + default_scenario_path().name
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="scenario TOML file: a path, or qpik:NAME for one shipped with qpik ("
        + ", ".join(PACKAGE_PREFIX + n for n in shipped(".toml"))
        + f"; default: {default})",
    )
    parser.add_argument(
        "--method",
        action="append",
        metavar="NAME",
        help="method to run instead of the config's (repeatable; default: the config's method "
        "key); 'all' runs every method: " + ", ".join(available_methods()),
    )
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress output (default: on stderr, a step bar on a terminal, else one line "
        f"as each method starts and ends and a heartbeat line every {HEARTBEAT:.0f} s)",
    )
    parser.add_argument(
        "--animate",
        metavar="FILE.gif",
        help="also write an animated GIF of the arm moving (needs qpik[plots]; with several "
        "methods, one FILE_<method>.gif each; default: none)",
    )


def _progress(name: str, quiet: bool):
    from .progress import progress_bar

    return progress_bar(
        desc=name, unit="step", leave=False, disable=quiet or not sys.stderr.isatty()
    )


def _check_solver_options(scenario: Scenario, robot: Robot) -> None:
    """Build the controller once so that ``controller.solver_options`` the solver rejects fail
    here, as one :class:`ConfigError`, before any step runs."""
    from ..controller import QPController

    options = scenario.controller.solver_options
    if not options:
        return
    try:
        QPController(robot, scenario.controller)
    except ConfigError as exc:
        message = str(exc)
        if message.startswith("solver_options"):  # name the table it came from
            raise ConfigError(f"controller.{message}") from None
        raise
    except QPIKError:
        raise
    except (TypeError, ValueError, AttributeError) as exc:
        raise ConfigError(
            f"controller.solver_options={options!r}: rejected by solver "
            f"{scenario.controller.solver!r}: {type(exc).__name__}: {exc}"
        ) from None


def _animation_paths(path: str | None, names: list[str]) -> dict[str, Path]:
    """``--animate FILE.gif``: the GIF of each method (``FILE.gif`` for one method,
    ``FILE_<method>.gif`` for several), checked before anything runs."""
    if path is None:
        return {}
    from .._optional import require
    from ..viz.animate import check_gif_path

    gif = check_gif_path(path)
    require("matplotlib", "plots", "qpik run --animate")
    require("PIL", "plots", "qpik run --animate")
    if len(names) == 1:
        return {names[0]: gif}
    return {name: gif.with_name(f"{gif.stem}_{name}{gif.suffix}") for name in names}


@command("run", "run a scenario (cold start + tracking) and print its metrics")(_add)
def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.config)
    names = args.method or [scenario.method]
    if "all" in names:
        names = ["qpik"] + [m for m in available_methods() if m != "qpik"]
    robot = scenario.build_robot()
    _check_solver_options(scenario, robot)
    gifs = _animation_paths(args.animate, names)
    methods = method_registry()
    results = []
    # on a terminal each method draws its step bar; elsewhere a line per method and heartbeats
    with Progress("qpik run", len(names), quiet=args.quiet, bar=False) as lines:
        for name in names:
            lines.start(name)
            with _progress(name, args.quiet) as bar:
                log = simulate(scenario, name, methods=methods, progress=bar)
            if gifs:
                from ..viz.animate import animate_log

                animate_log(log, robot, gifs[name])
            lines.end(name)
            results.append(
                compute_metrics(
                    log,
                    robot,
                    sync_tolerance=scenario.metrics.sync_tolerance,
                    window_skip=scenario.metrics.window_skip,
                )
            )
    if args.json:
        out: dict[str, object] = {
            "config": str(args.config or default_scenario_path()),
            "units": "SI (rad, rad/s, rad/s², rad/s³, m, m³, s)",
            "results": [m.to_dict() for m in results],
        }
        if gifs:
            out["animations"] = {name: str(gif) for name, gif in gifs.items()}
        print(json.dumps(out, indent=2))
    else:
        print(format_table(results))
        for m in results:
            if "final_orientation_error" in m.info:  # a pose scenario (qpik.sim.pose_run)
                print(
                    f"final orientation error ({m.method}): "
                    f"{m.info['final_orientation_error']:.3g} rad (max while holding "
                    f"{m.info['max_orientation_error_tracking']:.3g} rad)"
                )
            for note in m.notes:
                print(f"note ({m.method}): {note}")
        for name, gif in gifs.items():
            print(f"animation ({name}): {gif}")
    return 0
