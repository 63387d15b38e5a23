"""The scripts that produce the figures and tables (``python -m experiments.NAME``).

They draw with matplotlib, the ``qpik[plots]`` extra; without it, importing the package raises
:class:`~qpik.errors.MissingDependencyError` naming the extra.
"""

from qpik._optional import require

require("matplotlib", "plots", "the experiments")
