"""Registry of CLI subcommands: ``name -> (help, add_arguments, run)``."""

from __future__ import annotations

import argparse
from collections.abc import Callable

AddArgs = Callable[[argparse.ArgumentParser], None]
Run = Callable[[argparse.Namespace], int]
COMMANDS: dict[str, tuple[str, AddArgs, Run]] = {}


def command(name: str, help: str) -> Callable[[AddArgs], Callable[[Run], Run]]:
    """Register a subcommand: ``@command("run", "…")(add_arguments)`` decorating ``run``."""

    def with_args(add: AddArgs) -> Callable[[Run], Run]:
        def with_run(run: Run) -> Run:
            COMMANDS[name] = (help, add, run)
            return run

        return with_run

    return with_args
