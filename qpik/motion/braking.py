r"""Braking inside the joint box (``docs/design.md`` §12).

:meth:`~qpik.motion.online.ColdStart.retarget` and a first call from a moving state brake
first (``v = β v_prev``, the smallest ``β ∈ [0, 1]`` inside the box: the joint-space direction
is kept, so the end effector stays on its current path), then plan from where the arm is as
soon as the box holds rest. :meth:`~qpik.motion.online.ColdStart.stop` brakes the same way to
rest. :class:`BrakingPhase`, a base of :class:`~qpik.motion.online.ColdStart`, runs such a
cycle.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .step import CommandKind, MotionStatus, MotionStep

if TYPE_CHECKING:  # pragma: no cover
    from ..controller import QPController


def brake_command(v_prev: np.ndarray, box: Any) -> np.ndarray:
    r"""``v = β v_prev`` with the smallest ``β ∈ [0, 1]`` inside ``box``, else ``box.clip(0)``.

    Joint ``i`` needs ``lo_i ≤ β v_i ≤ hi_i``: ``β ∈ [lo_i/v_i, hi_i/v_i]`` (swapped for
    ``v_i < 0``), any ``β`` when ``v_i = 0`` and ``lo_i ≤ 0 ≤ hi_i``. Keeping the direction keeps
    the joint-space path, so the end effector decelerates along its current path.
    """
    lo, hi = box.lo, box.hi
    moving = v_prev != 0.0
    if np.any(~moving & ((lo > 0.0) | (hi < 0.0))):
        return box.clip(np.zeros_like(v_prev))
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = lo[moving] / v_prev[moving], hi[moving] / v_prev[moving]
    beta_lo = max(0.0, float(np.max(np.minimum(a, b)))) if a.size else 0.0
    beta_hi = min(1.0, float(np.min(np.maximum(a, b)))) if a.size else 1.0
    if beta_lo > beta_hi:
        return box.clip(np.zeros_like(v_prev))
    return box.clip(beta_lo * v_prev)


class BrakingPhase:
    """The braking cycles of an online cold start (module doc).

    The subclass (:class:`~qpik.motion.online.ColdStart`) sets the attributes below and
    provides ``_result``.
    """

    controller: QPController
    target: np.ndarray
    _status: MotionStatus

    def _result(self, *args: Any, **kwargs: Any) -> MotionStep:
        """The cycle's :class:`~qpik.motion.step.MotionStep` (the subclass's)."""
        raise NotImplementedError  # pragma: no cover

    def _brake(
        self,
        q: np.ndarray,
        v_prev: np.ndarray,
        a_prev: np.ndarray | None,
        x_hat: np.ndarray,
        *,
        stopping: bool,
    ) -> MotionStep:
        box = self.controller.box(q, v_prev, a_prev)
        v = brake_command(v_prev, box)
        if stopping and not np.any(v) and not np.any(v_prev):
            self._status = MotionStatus.STOPPED
        target = x_hat if stopping else self.target
        return self._result(v, x_hat, x_hat, target=target, kind=CommandKind.BRAKE)
