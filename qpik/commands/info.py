"""``qpik info``: the built-in arms, the files shipped with qpik and the installed QP solvers."""

from __future__ import annotations

import argparse

import numpy as np

from .._resources import KINDS, PACKAGE_PREFIX, data_dir, shipped
from ..robots import BUILTIN
from .registry import command


def _add(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--robot",
        choices=sorted(BUILTIN),
        metavar="NAME",
        help=f"show one built-in arm only: {', '.join(sorted(BUILTIN))} (default: every arm)",
    )


def summary(name: str) -> str:
    """The first sentence of a shipped file's leading comment (``#`` lines, or an XML
    ``<!-- -->`` block), or ``""``."""
    words: list[str] = []
    for line in (data_dir() / name).read_text(encoding="utf-8").splitlines():
        text = line.strip()
        if text.startswith("<?xml") or (not words and text in ("", "<!--")):
            continue
        text = text.removeprefix("<!--").removeprefix("#").removesuffix("-->").strip()
        if not text or not (line.lstrip().startswith(("#", "<!--")) or name.endswith(".xml")):
            break
        words += text.split()
        sentence = " ".join(words)
        end = sentence.find(". ")
        if end >= 0 or sentence.endswith("."):
            return sentence[: end + 1] if end >= 0 else sentence
    return " ".join(words)


def shipped_lines() -> list[str]:
    """The shipped scenarios and robot files, one per line, as ``qpik:NAME  summary``."""
    lines = ["shipped files (give them as qpik:NAME: qpik run --config, [robot] urdf, mjcf):"]
    for suffix, kind in KINDS.items():
        lines.append(f"  {kind}:")
        lines += [f"    {PACKAGE_PREFIX}{n}  {summary(n)}".rstrip() for n in shipped(suffix)]
    return lines


@command("info", "list the built-in arms, the shipped scenarios and robot files, the QP solvers")(
    _add
)
def run(args: argparse.Namespace) -> int:
    names = [args.robot] if args.robot else sorted(BUILTIN)
    for name in names:
        robot = BUILTIN[name]()
        lim = robot.limits
        print(f"{name}: n={robot.n}, convention={robot.convention}")
        print(f"  x(q=0) = {np.round(robot.position(np.zeros(robot.n)), 6)} m")
        print(f"  v_max = {lim.v_max} rad/s, a_max = {lim.a_max} rad/s^2")
    if args.robot:
        return 0
    print("\n".join(shipped_lines()))
    try:
        from ..solvers import available_solvers
    except ImportError:
        return 0
    print("solvers:", ", ".join(available_solvers()))
    return 0
