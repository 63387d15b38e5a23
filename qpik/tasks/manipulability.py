r"""Manipulability term: the paper's null-space motion ``z = k ∇w`` as a task.

.. math::

    z = k\,\nabla w(q), \qquad w = \sqrt{\det(J_v J_v^T)}

(``J_v`` the position Jacobian, ``∇w`` analytic from the kinematic Hessian,
``robot.tip_kinematics(q)``, or ``robot.kinematics(q)`` for a robot without it). It is a
null-space term (``nullspace = True``): its rows would be ``J = I, u = z``, and instead of
being stacked it sets the ``z`` of the damping term. With one weighted level that is
``½λ²‖v − z‖²``: with a position task the step is the closed form ``J_λ u + (I − J_λ J) z`` of
the paper ("Cold-Start ..."). With strict levels it is the final stage ``min ½‖v − z‖²``
keeping every level: the projection of ``z`` onto what the levels leave free. It belongs to
the last level (:mod:`qpik.hierarchy`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ..compiled.task_rows import KIND_MANIPULABILITY
from ..robots.tip import is_compiled_pass, manipulability_gradient
from .base import CheckedRows, CompiledSpec, Task, TaskRows, check_gain, identity, ones

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot


@dataclass(frozen=True, eq=False)
class ManipulabilityTask(Task):
    """``z = k ∇w(q)`` (module doc).

    Parameters
    ----------
    gain : float
        ``k`` [rad/s per m³/rad of manipulability gradient], ``>= 0``.
    """

    nullspace: ClassVar[bool] = True
    gain: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", check_gain("ManipulabilityTask.gain", self.gain))

    def compiled_spec(self, n: int) -> CompiledSpec | None:
        """The term for the compiled step (:class:`~qpik.tasks.base.CompiledSpec`: ``z +=
        k ∇w``); ``None`` for a subclass with its own ``compute``."""
        if type(self).compute is not ManipulabilityTask.compute:
            return None
        return CompiledSpec(KIND_MANIPULABILITY, 0, np.array([self.gain]), False)

    def compute(self, robot: Robot, q: np.ndarray) -> TaskRows:
        """``J = I``, ``u = k ∇w``."""
        n = q.shape[0]
        rows = CheckedRows if is_compiled_pass(robot) else TaskRows
        return rows(identity(n), self.gain * manipulability_gradient(robot, q), ones(n))
