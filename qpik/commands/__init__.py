"""CLI subcommands; importing this package registers them with :mod:`qpik.cli`."""

from . import bench, info, reproduce, run  # noqa: F401
