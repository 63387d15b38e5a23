r"""Damping task: joint velocities toward zero.

.. math::

    J = I_n, \qquad u = 0, \qquad \tfrac12 \|W^{1/2} v\|^2 .

In a level of its own below the others it picks, among the velocities that keep every level
above, the one of least weighted norm. Inside a strict level it damps that level like the
``λ²`` of the closed form (``weight = λ²`` [m²] next to a position task).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..compiled.task_rows import KIND_DAMPING
from .base import (
    CheckedRows,
    CompiledSpec,
    Task,
    TaskRows,
    check_weight,
    constant,
    filled,
    identity,
    weight_spec,
    zeros,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot


@dataclass(frozen=True, eq=False)
class DampingTask(Task):
    """``½‖W^{1/2} v‖²`` (module doc).

    Parameters
    ----------
    weight : float or (n,)
        ``W`` [task units² per (rad/s)²], ``>= 0``.
    """

    weight: Any = 1.0

    def __post_init__(self) -> None:
        try:
            shape = np.shape(self.weight)  # no conversion before the check
        except ValueError:  # ragged: check_weight says so
            shape = ()
        m = shape[0] if shape else None
        weight = constant(check_weight("DampingTask.weight", self.weight, m))
        object.__setattr__(self, "weight", weight)

    def compiled_spec(self, n: int) -> CompiledSpec | None:
        """The task for the compiled step (:class:`~qpik.tasks.base.CompiledSpec`); ``None``
        for a subclass with its own ``compute`` or a weight that is not for ``n`` joints."""
        w = self.weight
        if w.ndim == 1 and w.shape[0] == 1:
            w = filled(n, float(w[0]))
        if type(self).compute is not DampingTask.compute or w.shape[0] != n:
            return None
        return weight_spec(KIND_DAMPING, 0.0, w, None)

    def compute(self, robot: Robot, q: np.ndarray) -> TaskRows:
        """``J = I``, ``u = 0``."""
        n = q.shape[0]
        w = self.weight
        if w.ndim == 1 and w.shape[0] == 1 and n != 1:  # a scalar weight
            w = filled(n, float(w[0]))
        return CheckedRows(identity(n), zeros(n), w)
