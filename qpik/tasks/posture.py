r"""Posture task: the joints toward a reference configuration.

.. math::

    J = I_n, \qquad u = K (q^* - q),

a joint-space task (rows in rad/s), usually on a lower level than the tool's pose so that it
only uses the freedom the pose leaves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import check_vector
from ..compiled.task_rows import KIND_POSTURE
from ..errors import InvalidInputError
from .base import (
    CheckedRows,
    CompiledSpec,
    Targeted,
    Task,
    TaskRows,
    check_gain,
    check_weight,
    constant,
    identity,
    overwrite,
    weight_spec,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot


@dataclass(frozen=True, eq=False)
class PostureTask(Targeted, Task):
    """Drive the joints to ``target`` (module doc).

    :meth:`set_target` moves the reference in place (one task for a whole run);
    :meth:`with_target` makes a new task. ``target`` is a read-only view of the task's array.

    Parameters
    ----------
    target : (n,) array
        Reference configuration ``q*`` [rad].
    gain : float
        ``K`` [1/s].
    weight : float or (n,) or (n, n)
        ``W`` [1/(rad/s)²].
    """

    target: Any
    gain: float = 1.0
    weight: Any = 1.0

    def __post_init__(self) -> None:
        target = check_vector("PostureTask.target", self.target)
        object.__setattr__(self, "target", constant(target))
        object.__setattr__(self, "gain", check_gain("PostureTask.gain", self.gain))
        weight = check_weight("PostureTask.weight", self.weight, target.shape[0])
        object.__setattr__(self, "weight", constant(weight))
        object.__setattr__(self, "_live", np.array(target, dtype=float))  # the compiled step's
        self._live: np.ndarray  # (declared here: a class-level annotation would be a field)

    def set_target(self, target: object) -> None:
        """Move the reference to ``q*`` (n,) [rad] (finite real numbers, the same ``n``), in
        place."""
        n = self.target.shape[0]
        overwrite(self, "target", check_vector("PostureTask.target", target, n))
        self._live[:] = self.target

    def compiled_spec(self, n: int) -> CompiledSpec | None:
        """The task for the compiled step (:class:`~qpik.tasks.base.CompiledSpec`); ``None``
        for a subclass with its own ``compute`` or a target that is not ``(n,)``."""
        if type(self).compute is not PostureTask.compute or self.target.shape[0] != n:
            return None
        return weight_spec(KIND_POSTURE, self.gain, self.weight, self._live)

    def compute(self, robot: Robot, q: np.ndarray) -> TaskRows:
        """``J = I``, ``u = K (q* − q)``."""
        n = q.shape[0]
        if self.target.shape[0] != n:
            raise InvalidInputError(
                f"PostureTask.target must have shape ({n},) for this {n}-joint robot, got "
                f"{self.target.shape}"
            )
        u = self.gain * (self.target - q)
        clean = u.dtype == np.float64 and u.shape == (n,) and math.isfinite(np.add.reduce(u))
        return (CheckedRows if clean else TaskRows)(identity(n), u, self.weight)
