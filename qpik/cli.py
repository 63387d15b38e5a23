"""The ``qpik`` command line.

Subcommands live in :mod:`qpik.commands` and register in :mod:`qpik.commands.registry`.
A user error prints one line to stderr and exits with code 2, without a traceback: any
:class:`~qpik.errors.QPIKError` (bad config, unknown solver, bad value), an ``OSError`` on a
file or folder the user named (missing, a directory, not writable) and a decoding error of a
file that is not UTF-8.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from . import __version__
from .commands.checkout import require_checkout
from .commands.registry import COMMANDS
from .errors import QPIKError

#: subcommands that run the repository's ``experiments/``, found in the source checkout
#: (:mod:`qpik.commands.checkout`; the wheel installs the library only)
CHECKOUT_COMMANDS = ("bench", "reproduce")


def _load_commands() -> None:
    # Importing the modules registers their subcommands.
    from . import commands  # noqa: F401  (import registers the subcommands)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    _load_commands()
    parser = argparse.ArgumentParser(
        prog="qpik",
        description="Constrained inverse-kinematics control of redundant arms (SI units).",
    )
    parser.add_argument("--version", action="version", version=f"qpik {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (text, add, _run) in sorted(COMMANDS.items()):
        add(sub.add_parser(name, help=text, description=text))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``qpik`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        if args.command in CHECKOUT_COMMANDS:
            require_checkout(args.command)
        return COMMANDS[args.command][2](args)
    except QPIKError as exc:
        return _fail(args.command, str(exc))
    except OSError as exc:  # a file or folder named by the user: missing, a directory, ...
        where = f": {exc.filename}" if exc.filename else ""
        return _fail(args.command, f"{exc.strerror or exc}{where}")
    except UnicodeError as exc:  # a file named by the user that is not UTF-8 text
        return _fail(args.command, f"cannot decode text: {exc}")


def _fail(command: str, message: str) -> int:
    """Print ``message`` as one line on stderr; return the user-error exit code, 2."""
    print(f"qpik {command}: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
