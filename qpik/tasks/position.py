r"""Position task: one point of the tool toward a target position.

.. math::

    e = p^* - p(q), \qquad J = J_v(q), \qquad u = \dot p^* + K e ,

``J_v`` the position Jacobian (``robot.jacobian(q)``, the linear rows of the pose Jacobian)
and ``ṗ*`` an optional feed-forward velocity [m/s]. With ``u`` given directly this is the task
of :meth:`qpik.controller.QPController.step`'s ``u`` form.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ..compiled.jit import jit
from ..compiled.task_rows import KIND_POSITION
from ..robots.chain import MAX_LENGTH
from ..robots.tip import is_compiled_pass, position_and_jacobian
from .base import (
    CheckedRows,
    CompiledSpec,
    Driven,
    Task,
    TaskRows,
    check_gain,
    check_optional_vector,
    check_point,
    check_weight,
    constant,
    overwrite,
    weight_spec,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot

_F64 = np.dtype(np.float64)


@dataclass(frozen=True, eq=False)
class PositionTask(Driven, Task):
    """Drive the tip position to ``target`` (module doc).

    One task can serve a whole run: :meth:`set_target`, :meth:`set_feedforward` and
    :meth:`set_scalable` change it in place for the next ``compute`` (checked as by the
    constructor); :meth:`with_target` makes a new task instead. The fields are read-only views
    of the task's own arrays (they show the values set later: copy one to keep it).

    Parameters
    ----------
    target : (3,) array
        Target position ``p*`` [m], world frame.
    gain : float
        ``K`` [1/s].
    weight : float, (3,) or (3, 3)
        ``W`` [1/(m/s)²] (relative to the other tasks of the level).
    feedforward : (3,) array, optional
        ``ṗ*`` [m/s].
    scalable : (3,) array, optional
        Feed-forward [m/s] scaled by the step's ``s`` (first level only).
    """

    target: Any
    gain: float = 1.0
    weight: Any = 1.0
    feedforward: Any = None
    scalable: Any = None
    _FF_SIZE: ClassVar[int] = 3
    _TARGET_SIZE: ClassVar[int] = 3

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "target", constant(check_point("PositionTask.target", self.target)))
        set_(self, "gain", check_gain("PositionTask.gain", self.gain))
        set_(self, "weight", constant(check_weight("PositionTask.weight", self.weight, 3)))
        for name in ("feedforward", "scalable"):
            value = check_optional_vector(f"PositionTask.{name}", getattr(self, name), 3)
            set_(self, name, constant(value))
        self._start_live()

    def set_target(self, target: object) -> None:
        """Move the target to ``p*`` (3,) [m] (finite real numbers within 100 m), in place; a
        float64 (3,) target is checked and written in one kernel call."""
        x, buf = target, self.target.base
        fast = (
            x.__class__ is np.ndarray
            and x.dtype is _F64
            and x.shape == (3,)
            and buf.__class__ is np.ndarray
            and buf.flags.writeable
        )
        if not (fast and point_kernel(x, buf)):
            overwrite(self, "target", check_point("PositionTask.target", target))
        self._live_target()

    def compiled_spec(self, n: int) -> CompiledSpec | None:
        """The task for the compiled step (:class:`~qpik.tasks.base.CompiledSpec`); ``None``
        for a subclass with its own ``compute``."""
        if type(self).compute is not PositionTask.compute:
            return None
        return weight_spec(KIND_POSITION, self.gain, self.weight, self._live)

    def error(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        """``p* − p(q)`` (3,) [m]."""
        return self.target - robot.position(q)

    def compute(self, robot: Robot, q: np.ndarray) -> TaskRows:
        """``J = J_v`` (3, n), ``u = ṗ* + K (p* − p)``."""
        x, jac = position_and_jacobian(robot, q)
        u = self.gain * (self.target - x)
        if self.feedforward is not None:
            u += self.feedforward
        rows = CheckedRows if is_compiled_pass(robot) else TaskRows
        return rows(jac, u, self.weight, self.scalable)


@jit()
def point_kernel(x, out):
    """``out = x`` (3,) and ``True`` if every entry is finite and within ``MAX_LENGTH`` [m];
    else ``False`` and ``out`` unchanged (:func:`~qpik.tasks.base.check_point`'s test)."""
    for i in range(3):
        if not abs(x[i]) <= MAX_LENGTH:  # NaN too
            return False
    for i in range(3):
        out[i] = x[i]
    return True
