"""The result objects of the hot steps: one buffer per step, fields built on first access."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..bounds import JointBox
from ..limits.relax import Relaxed, relax_rows
from ..step import StepResult, StepStatus

#: the status of each kernel status code (:data:`qpik.compiled.qp_kernels.STATUS_OPTIMAL`, ...)
STATUSES = (StepStatus.OPTIMAL, StepStatus.BOUND_LIMITED, StepStatus.UNREACHABLE)
#: the name :mod:`qpik.engine.tasks` imports
_STATUSES = STATUSES


class HotStepResult(StepResult):
    """A :class:`~qpik.controller.StepResult` from the hot path.

    ``v`` is a view of the step's buffer (layout of :func:`out_views`); ``x``, ``w``, ``box``
    and ``active`` are built from that buffer on first access and then kept, so that a step
    allocates one array. ``scale`` is 1 (the general forms set it), ``message`` empty,
    ``levels_solved`` 1 (the one level of the ``u`` form, as on the general path); fields that a
    later version of :class:`StepResult` adds with a default read as that default.
    """

    scale = 1.0
    levels_solved = 1
    _bounded = True  # the QP's box (False: the closed form's unbounded box)

    def __getattr__(self, name: str) -> Any:
        d = self.__dict__
        v: Any = d.get("v")
        out = None if v is None else v.base
        if out is None:  # not a lazily built instance (e.g. ``dataclasses.replace``)
            raise AttributeError(name)
        n = v.shape[0]
        if name == "x":
            value = out[n : n + 3]
        elif name == "w":
            value = float(out[7 * n + 3])
        elif name == "box":
            if self._bounded:
                value = JointBox(
                    out[n + 3 : 2 * n + 3],
                    out[2 * n + 3 : 3 * n + 3],
                    out[3 * n + 3 : 4 * n + 3].astype(np.int8),
                    out[4 * n + 3 : 5 * n + 3].astype(np.int8),
                    out[5 * n + 3 : 6 * n + 3] != 0.0,
                )
            else:
                value = JointBox.unbounded(n)
        elif name == "active":
            value = out[6 * n + 3 : 7 * n + 3] != 0.0 if self._bounded else np.zeros(n, bool)
        else:
            field = type(self).__dataclass_fields__.get(name)
            if field is None or field.default is field.default_factory:  # no default: a bug
                raise AttributeError(name)
            value = field.default
        d[name] = value
        return value


class DLSStepResult(HotStepResult):
    """A :class:`HotStepResult` of the closed form: the unbounded box, no QP level solved."""

    _bounded = False
    levels_solved = 0  # the closed form solves no QP level (DLSController's general path)


#: an instance without ``__init__`` (the fields go into its ``__dict__``)
new_instance = object.__new__
UNREACHABLE = StepStatus.UNREACHABLE


def build_result(cls: type, out: np.ndarray, n: int, code: int, t0: float) -> HotStepResult:
    """A ``cls`` (:class:`HotStepResult` or a subclass) on the step buffer ``out``: ``v`` its
    first ``n`` entries, the status of ``code``, the solve time since ``t0`` [s]."""
    res: HotStepResult = new_instance(cls)
    d = res.__dict__
    d["v"] = out[:n]
    d["status"] = status = STATUSES[code]
    if status is UNREACHABLE:
        d["unreachable"] = True
    d["solve_time"] = time.perf_counter() - t0
    return res


#: daqp's exit flag in a workspace's handles row (int32 view; :mod:`qpik.compiled.daqp_binding`)
EXITFLAG = 2 * 8 + 8
#: the exit flag preset before a solve: still there, daqp's solve did not run
UNSET = -(2**31)


def relax_on_out(
    out: np.ndarray, n: int, G: np.ndarray, h: np.ndarray, soft: Any, solver: Any
) -> Relaxed | None:
    """The limit rows ``G v ≤ h`` whose ``soft`` flag is set (a bool for all, or a (p,) bool
    array: a collision limit's rows) relaxed to the least violation the step's box allows, the
    others held (:func:`qpik.limits.relax.relax_rows`, the general path's relaxation, with the
    phase-1 ``solver``). The box is the one a kernel wrote into the step buffer ``out`` (layout
    of :func:`~qpik.compiled.step_kernels.out_views`) before its QP. ``None`` without
    relaxable rows or when none needed relaxing (the failure is not theirs)."""
    mask = np.full(G.shape[0], soft, dtype=bool) if soft.__class__ is bool else soft
    if not mask.any():
        return None
    lo, hi = out[n + 3 : 2 * n + 3].copy(), out[2 * n + 3 : 3 * n + 3].copy()
    box = JointBox(lo, hi, np.zeros(n, np.int8), np.zeros(n, np.int8), np.zeros(n, bool))
    relaxed = relax_rows(G, h, None, mask, box, solver)
    return relaxed if relaxed.count else None
