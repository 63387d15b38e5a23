"""Baselines: the methods qpik is compared against, on the same scenario and log format.

Every method is ``run(setup: qpik.sim.simulate.Setup, progress=None) -> qpik.sim.log.SimLog`` and is
looked up by name in :data:`METHODS` (``qpik.sim.simulate.simulate`` merges it with qpik's own
``"qpik"``). Modules are imported on first use, so optional dependencies (ruckig, mink) are only
needed by the methods that use them.

=============  ==============================================================================
name           method
=============  ==============================================================================
lm             LM IK for the current target every step, commanded directly (:mod:`.lm`)
lm_loop        first-order joint-space loop toward the LM IK solution (:mod:`.lm`)
quintic        joint-space quintic to an in-limit IK ``q*``, then tracking (:mod:`.quintic`)
ruckig         Ruckig jerk-limited motion to the same ``q*``, then tracking (:mod:`.ruckig`)
mink           mink ``solve_ik`` toward the start, then tracking (:mod:`.mink`)
paper          the paper: static DLS cold start, jump to ``q*``, DLS tracking (:mod:`.paper`)
paper_motion   the paper's iterations executed as motion, then DLS tracking (:mod:`.paper`)
=============  ==============================================================================

The in-limit ``q*`` of quintic and ruckig: the paper's static DLS iterations from ``q_home``
with joint clamping to the position limits (:data:`.common.IK_SOLUTION`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

_TABLE = {
    "lm": ("lm", "run"),
    "lm_loop": ("lm", "run_loop"),
    "quintic": ("quintic", "run"),
    "ruckig": ("ruckig", "run"),
    "mink": ("mink", "run"),
    "paper": ("paper", "run"),
    "paper_motion": ("paper", "run_motion"),
}


def _lazy(module: str, func: str) -> Callable[..., Any]:
    def run(setup: Any, progress: Any = None) -> Any:
        mod = importlib.import_module(f"{__name__}.{module}")
        return getattr(mod, func)(setup, progress)

    run.__name__ = f"{module}.{func}"
    run.__doc__ = f"Run :func:`baselines.{module}.{func}`."
    return run


#: Baseline methods by name.
METHODS: dict[str, Callable[..., Any]] = {name: _lazy(*spec) for name, spec in _TABLE.items()}

__all__ = ["METHODS"]
