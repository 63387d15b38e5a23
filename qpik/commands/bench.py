"""``qpik bench``: per-step latency of the controllers against mink and pink.

Runs :mod:`experiments.bench_step` in this process and writes ``bench_step.json`` and
``bench_step.md`` (the table) into ``--out``; prints the table. ``--quick`` is the CI smoke
run (a few hundred steps per case); the report's numbers come from the default 10,000.
"""

from __future__ import annotations

import argparse

from .checkout import require_checkout
from .registry import command

QUICK_STEPS = 200  # keep equal to experiments.bench_step.QUICK_STEPS
FULL_STEPS = 10_000
DEFAULT_OUT = "results/bench"


def _add(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"output folder of bench_step.json and bench_step.md (default: {DEFAULT_OUT})",
    )
    parser.add_argument(
        "--quick", action="store_true", help=f"{QUICK_STEPS} steps per case, short procedures (CI)"
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        metavar="N",
        help=f"timed steps per case (default {FULL_STEPS:,}; {QUICK_STEPS} with --quick)",
    )


@command("bench", "per-step latency benchmark against mink and pink (JSON + markdown table)")(_add)
def run(args: argparse.Namespace) -> int:
    require_checkout("bench")  # experiments/ of the source checkout, not of the wheel
    from experiments.bench_step import run as bench

    res = bench(args.out, args.quick, args.steps)
    print(res["table"])
    print(f"qpik bench: {res['wall_time_s']:.1f} s; wrote {', '.join(res['files'])}")
    return 0
