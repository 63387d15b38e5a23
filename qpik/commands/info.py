"""``qpik info``: the built-in arms and the installed QP solvers."""

from __future__ import annotations

import argparse

import numpy as np

from ..robots import BUILTIN
from .registry import command


def _add(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", choices=sorted(BUILTIN), help="show one arm only")


@command("info", "list the built-in arms (DH tables, limits) and the installed QP solvers")(_add)
def run(args: argparse.Namespace) -> int:
    names = [args.robot] if args.robot else sorted(BUILTIN)
    for name in names:
        robot = BUILTIN[name]()
        lim = robot.limits
        print(f"{name}: n={robot.n}, convention={robot.convention}")
        print(f"  x(q=0) = {np.round(robot.position(np.zeros(robot.n)), 6)} m")
        print(f"  v_max = {lim.v_max} rad/s, a_max = {lim.a_max} rad/s^2")
    try:
        from ..solvers import available_solvers
    except ImportError:
        return 0
    print("solvers:", ", ".join(available_solvers()))
    return 0
