r"""The hot step of the general QP forms: any task rows, a task weight, user rows, task scaling.

:meth:`GeneralStep.step` runs the compiled state (kinematics, ``z``, the joint box:
:func:`qpik.compiled.step_kernels.state`), the compiled QP assembly and progress ratio
(:mod:`qpik.compiled.qp_kernels`) for

* the position task (``u`` (3,), ``J`` the position Jacobian) or the pose task (``u`` (6,),
  ``J = [J_v; J_ω]``, the world-frame (LOCAL_WORLD_ALIGNED) Jacobian of the tool point, whose
  angular rows are the joint axes);
* an optional task weight ``W`` (m, m), user rows ``G v ≤ h`` and task scaling ``u_s`` (m,),

then the QP. With daqp's C routines bound (:mod:`qpik.compiled.daqp_direct`) all of it is one
kernel (:mod:`qpik.compiled.general_kernels`, daqp workspaces per shape: the ``n``-variable
QP, the scaled ``n + 1`` and, with the strict priority, the ``z`` stage); otherwise the QPs go
to the controller's solver kind through :mod:`qpik.solvers` (its own two workspaces; the
strict form is left to the general path there). Task scaling is the rule of
:meth:`qpik.controller.QPController.step`: first ``u + u_s`` (``s = 1``); if that leaves a
joint at a bound, the scaled QP with the nearly undamped task (``ε`` =
``max(strict_regularization, 1e-7)``) sets ``s ∈ [0, 1]``. With ``priority="strict"`` the step
is :meth:`qpik.hierarchy.Cascade.strict` of the ``u`` form: the task (``J``, ``u``, ``W``,
``u_s``) as stage 1, then ``min ½‖v − z‖²`` keeping it. The step returns ``None`` whenever
the general path must decide (an input it cannot take, a solver failure in any stage: the
general path then runs the whole step and reports its fallback).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..solvers import QP, make_solver
from ..step import StepStatus
from ..tasks.base import weight_sqrt
from .daqp_direct import DaqpDirect
from .general_kernels import general_size, general_step_kernel, general_views
from .qp_kernels import (
    ACTIVE_TOL,
    BOX_VIOLATION_TOL,
    SOLVER_FAILED,
    STATUS_BOUND_LIMITED,
    STATUS_OPTIMAL,
    finish_kernel,
    progress_ratio_kernel,
    weighted_qp_kernel,
)
from .results import HotStepResult
from .step_kernels import EMPTY, OK, out_views, state_kernel, workspace_views

_NO_W = np.zeros((0, 0))
_STATUSES = (StepStatus.OPTIMAL, StepStatus.BOUND_LIMITED, StepStatus.UNREACHABLE)
_F64 = np.dtype(np.float64)


def _vector(x: object, size: int) -> np.ndarray | None:
    """``x`` if it is a float64 vector of ``size`` entries (else ``None``); the kernels check
    that it is finite."""
    if x.__class__ is not np.ndarray or x.dtype is not _F64 or x.shape != (size,):  # type: ignore[attr-defined]
        return None
    return x  # type: ignore[return-value]


def _matrix(x: object, rows: int | None, cols: int) -> np.ndarray | None:
    """``x`` if it is a float64 matrix of ``cols`` columns (and ``rows`` rows), else ``None``."""
    if not isinstance(x, np.ndarray) or x.dtype != _F64 or x.ndim != 2 or x.shape[1] != cols:
        return None
    if rows is not None and x.shape[0] != rows:
        return None
    return x


def _finite(*arrays: np.ndarray | None) -> bool:
    return all(a is None or bool(np.all(np.isfinite(a))) for a in arrays)


class GeneralStep:
    """The general-form step of one :class:`~qpik.compiled.hot.QPHotPath` (module doc)."""

    def __init__(self, hot: Any) -> None:
        cfg = hot.controller.config
        n = hot.n
        self.hot = hot
        self.n = n
        self.eps = max(float(cfg.strict_regularization), 1e-7)
        self.scale_weight = float(cfg.scale_weight)
        self.strict = cfg.priority == "strict"
        self.regularization = float(cfg.strict_regularization)
        self._solvers = {
            key: make_solver(cfg.solver, cfg.solver_options, fast=True) for key in ("v", "s")
        }
        _params, kin, lim, self._z, *_ = workspace_views.py_func(hot.ws)
        self._J = kin[3 : 3 + 3 * n].reshape((3, n))
        self._axes = kin[3 + 4 * n : 3 + 7 * n].reshape((n, 3))
        self._lim = lim
        self._J6 = np.empty((6, n))
        self._P, self._c = np.empty((n, n)), np.empty(n)
        self._Ps, self._cs = np.empty((n + 1, n + 1)), np.empty(n + 1)
        self._W_ok: tuple[int, np.ndarray] | None = None
        self._W_half = _NO_W
        self._settings = getattr(hot.general_solver, "settings", {})
        self._fused = general_step_kernel() if hot.backend == "daqp-direct" else None
        self._spaces: dict[tuple[int, int], tuple[Any, ...]] = {}

    def reset(self) -> None:
        for solver in self._solvers.values():
            solver.reset()
        for _gws, *solvers, _views in self._spaces.values():
            for solver in solvers:
                solver.reset()

    def _space(self, m: int, p: int) -> tuple[Any, ...]:
        """The fused kernel's buffer and daqp workspaces for ``m`` task rows, ``p`` user rows."""
        space = self._spaces.get((m, p))
        if space is None:
            n = self.n
            gws = np.zeros(general_size.py_func(n, m, p))
            gws[:7] = n, m, p, 0.0, 0.0, self.eps, self.scale_weight
            gws[8], gws[9] = (1.0 if self.strict else 0.0), self.regularization
            views = general_views.py_func(gws)
            qp1, qp2, qp3 = views[6], views[7], views[8]
            solvers = []
            for P, c, A, lo, hi, x, lam in (qp1, qp2):
                solvers.append(DaqpDirect(self._settings, P, c, lo, hi, x, lam, A if p else None))
            if self.strict:
                P, c, A, lo, hi, x, lam = qp3
                solvers.append(DaqpDirect(self._settings, P, c, lo, hi, x, lam, A))
            else:  # the z stage's workspace is never solved: stand-in handles
                solvers.append(solvers[0])
            space = self._spaces[(m, p)] = (gws, *solvers, views)
        return space

    def _fused_step(self, q, v_prev, u, z, a_prev, lam, k, Wm, u_s, Gm, hm, m):  # type: ignore[no-untyped-def]
        """The step in :func:`~qpik.compiled.general_kernels.general_step_kernel`."""
        t0 = time.perf_counter()
        hot = self.hot
        p = 0 if Gm is None else Gm.shape[0]
        gws, first, scaled, second, views = self._space(m, p)
        u_sv, W, G, h, *_ = views
        gws[3] = 0.0 if Wm is _NO_W else 1.0
        if Wm is not _NO_W:
            W[...] = Wm
            if self.strict:
                views[9][3][...] = self._W_half
        gws[4] = 0.0 if u_s is None else 1.0
        if u_s is not None:
            u_sv[...] = u_s
        if p:
            G[...] = Gm
            h[...] = hm
        out = np.empty(hot.out_size)
        try:
            code = self._fused(
                q, v_prev, u, EMPTY if z is None else z, EMPTY if a_prev is None else a_prev,
                float(lam), float(k), hot.ws, out, gws, first.handles, scaled.handles,
                second.handles,
            )  # fmt: skip
        except TypeError:  # an argument the compiled signature does not take
            return None
        if code < 0:
            if code <= SOLVER_FAILED:
                (first, scaled, second)[min(SOLVER_FAILED - code, 2)].reset()
            return None
        res = object.__new__(HotStepResult)
        d = res.__dict__
        d["v"] = out[: self.n]
        d["status"] = status = _STATUSES[code]
        d["scale"] = float(gws[7])
        if self.strict:
            d["levels_solved"] = 1
        if status is StepStatus.UNREACHABLE:
            d["unreachable"] = True
        d["solve_time"] = time.perf_counter() - t0
        return res

    def jacobian(self, rows: int) -> np.ndarray:
        """The task Jacobian of the last state: position (3, n) or pose (6, n) [m/rad, 1]."""
        if rows == 3:
            return self._J
        J6 = self._J6
        J6[:3] = self._J
        J6[3:] = self._axes.T
        return J6

    def _weight(self, W: object, m: int) -> np.ndarray | None:
        Wm = _matrix(W, m, m)
        if Wm is None:
            return None
        if self._W_ok is not None and self._W_ok[0] == id(W) and np.array_equal(self._W_ok[1], Wm):
            return Wm
        if not np.allclose(Wm, Wm.T) or np.min(np.linalg.eigvalsh(Wm)) < -1e-12:
            return None  # the general path raises the error
        self._W_ok = (id(W), Wm.copy())
        self._W_half = weight_sqrt(Wm)  # the rows the strict z stage keeps: W^{1/2} J
        return Wm

    def _solve(self, key: str, qp: QP) -> np.ndarray | None:
        solver = self._solvers[key]
        try:
            out = solver.solve(qp)
        except Exception:  # a solver fault: the general path decides (fallback)
            solver.reset()
            return None
        x = out.x
        if not out.found or x is None:
            return None
        x = np.asarray(x, dtype=float)
        if x.shape != (qp.n,) or not np.all(np.isfinite(x)):
            solver.reset()
            return None
        if np.any(x < qp.lb - BOX_VIOLATION_TOL) or np.any(x > qp.ub + BOX_VIOLATION_TOL):
            solver.reset()
            return None
        return x

    def step(
        self,
        q: object,
        v_prev: object,
        u: object,
        z: object = None,
        *,
        a_prev: object = None,
        G: object = None,
        h: object = None,
        W: object = None,
        u_scalable: object = None,
        damping: float | None = None,
        nullspace_gain: float | None = None,
    ) -> Any:
        """One step, or ``None`` (then the general path runs it). ``u`` (3,) is the position
        task, ``u`` (6,) the pose task (module doc); the rest as
        :meth:`qpik.controller.QPController.step`."""
        t0 = time.perf_counter()
        hot, n = self.hot, self.n
        ctrl = hot.controller
        if ctrl.solver is not hot.general_solver or ctrl.limits is not hot.limits:
            return None
        m = u.shape[0] if isinstance(u, np.ndarray) and u.ndim == 1 else 0
        if m not in (3, 6):
            return None
        u = _vector(u, m)
        lam = hot.damping if damping is None else damping
        k = hot.gain if nullspace_gain is None else nullspace_gain
        if u is None or not (0.0 <= lam < np.inf and 0.0 <= k < np.inf):
            return None
        u_s = None if u_scalable is None else _vector(u_scalable, m)
        Wm = _NO_W if W is None else self._weight(W, m)
        if (u_scalable is not None and u_s is None) or Wm is None or ((G is None) != (h is None)):
            return None
        Gm = hm = None
        if G is not None:
            Gm = _matrix(G, None, n)
            hm = None if Gm is None else _vector(h, Gm.shape[0])
            if hm is None:
                return None
        if self._fused is not None:
            return self._fused_step(q, v_prev, u, z, a_prev, lam, k, Wm, u_s, Gm, hm, m)
        if self.strict or not _finite(u, u_s, Gm, hm):
            return None  # the strict cascade is compiled with daqp's C routines only
        out = np.empty(hot.out_size)
        try:
            code = state_kernel(
                q, v_prev, EMPTY if z is None else z, EMPTY if a_prev is None else a_prev,
                float(k), hot.ws, out,
            )  # fmt: skip
        except TypeError:  # an argument the compiled signature does not take
            return None
        if code != OK:
            return None
        v, _x, lo, hi, _ls, _hs, _rel, active, scal = out_views.py_func(out, n)
        J = self.jacobian(m)
        lim = self._lim
        u_all = u if u_s is None else u + u_s
        ratio = progress_ratio_kernel(J, u_all, q, lim[0], lim[1], lim[5])
        scal[1] = ratio
        P, c = self._P, self._c
        scal[2] = weighted_qp_kernel(J, u_all, self._z, lam, Wm, EMPTY, 0.0, P, c)
        x = self._solve("v", QP(P, c, lo, hi, Gm, hm))
        if x is None:
            return None
        s = 1.0
        if u_s is not None and np.any((x <= lo + ACTIVE_TOL) | (x >= hi - ACTIVE_TOL)):
            Ps, cs = self._Ps, self._cs
            weighted_qp_kernel(J, u, self._z, self.eps, Wm, u_s, self.scale_weight, Ps, cs)
            Gs = None if Gm is None else np.hstack([Gm, np.zeros((Gm.shape[0], 1))])
            lbs, ubs = np.append(lo, 0.0), np.append(hi, 1.0)
            xs = self._solve("s", QP(Ps, cs, lbs, ubs, Gs, hm))
            if xs is None:
                return None
            x, s = np.ascontiguousarray(xs[:n]), min(max(float(xs[n]), 0.0), 1.0)
        code = finish_kernel(x, lo, hi, v, active, ratio)
        if code < 0:
            return None
        if code == STATUS_OPTIMAL and s < 1.0 - 1e-9:
            code = STATUS_BOUND_LIMITED
        res = object.__new__(HotStepResult)
        d = res.__dict__
        d["v"] = v
        d["status"] = status = _STATUSES[code]
        d["scale"] = s
        if status is StepStatus.UNREACHABLE:
            d["unreachable"] = True
        d["solve_time"] = time.perf_counter() - t0
        return res
