"""The rows of a list of limits for the compiled steps (:class:`~qpik.controller.QPController`
hands them to its compiled engines): :func:`compiled_rows`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .collision import CollisionLimit
from .linear import LinearLimit


def compiled_rows(
    limits: Sequence[Any], q: object, v_prev: object, dt: float
) -> tuple[np.ndarray | None, np.ndarray | None, Any]:
    """The rows ``(G, h, soft)`` of ``limits`` for the compiled steps, when each limit is a
    :class:`CollisionLimit` whose fused kernel runs at ``(q, v_prev)``
    (:meth:`CollisionLimit.compute_with_velocity`; relaxable rows) or a
    :class:`~qpik.limits.LinearLimit` (hard rows), in the order of ``limits``, as the general
    path stacks them; ``soft`` says which rows are relaxable: a bool for all of them, or a (p,)
    bool array. ``(None, None, None)`` otherwise (the general path takes the limits). One
    limit's arrays are its own buffers (the step reads them before the next call)."""
    if not isinstance(limits, (list, tuple)) or not limits or q.__class__ is not np.ndarray:
        return None, None, None
    parts, kinds = [], []
    for limit in limits:
        kind = limit.__class__
        if kind is CollisionLimit:
            rows = limit.fused_arrays(q, v_prev, dt)
        elif kind is LinearLimit and limit.G.shape[1] == q.shape[0]:
            own = limit.compute(None, q, dt)
            rows = (own.G, own.h)
        else:
            rows = None
        if rows is None:
            return None, None, None
        parts.append((rows[0], rows[1]))
        kinds.append(kind is CollisionLimit)
    if len(parts) == 1:
        return parts[0][0], parts[0][1], kinds[0]
    soft = np.concatenate([np.full(g.shape[0], k) for (g, _h), k in zip(parts, kinds, strict=True)])
    return np.vstack([g for g, _h in parts]), np.concatenate([h for _g, h in parts]), soft
