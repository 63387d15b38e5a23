"""Pictures of motion: an animated GIF of a run, and a live 3-D view in the browser.

* :func:`animate_log` (:mod:`qpik.viz.animate`, the ``qpik[plots]`` extra): a GIF of a
  :class:`~qpik.sim.log.SimLog`, what ``qpik run --animate FILE.gif`` writes;
* :func:`live` (:mod:`qpik.viz.live`, the ``qpik[viz]`` extra): a viser page redrawn from the
  user's own loop by ``view.update(q)``.

Neither extra is imported until used.
"""

from __future__ import annotations

from .animate import animate_log, arm_points
from .live import LiveView, live

__all__ = ["LiveView", "animate_log", "arm_points", "live"]
