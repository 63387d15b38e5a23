"""CLI subcommands; importing this package registers them with :mod:`qpik.cli`."""

from . import info, reproduce, run  # noqa: F401
