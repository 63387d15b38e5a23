"""CLI subcommands; importing this package registers them with :mod:`qpik.cli`."""

from . import info, run  # noqa: F401
