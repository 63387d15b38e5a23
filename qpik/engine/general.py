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
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..compiled.daqp_direct import DaqpDirect
from ..compiled.general_kernels import (
    NEW_WEIGHT,
    STAGE_CENTER,
    STAGE_PINNED,
    STAGE_SOLVED,
    general_size,
    general_step_kernel,
    general_views,
    task_step_kernel,
)
from ..compiled.qp_kernels import (
    ACTIVE_TOL,
    BOX_VIOLATION_TOL,
    SOLVER_FAILED,
    STATUS_BOUND_LIMITED,
    STATUS_OPTIMAL,
    UNREACHABLE_RATIO,
    finish_kernel,
    progress_ratio_kernel,
    weighted_qp_kernel,
)
from ..compiled.step_kernels import BAD_INPUT, EMPTY, OK, out_views, state_kernel, workspace_views
from ..solvers import QP, make_solver
from ..step import StepStatus
from ..tasks.base import weight_sqrt
from .results import (
    EXITFLAG,
    STATUSES,
    UNREACHABLE,
    UNSET,
    HotStepResult,
    new_instance,
    relax_on_out,
)

_NO_W = np.zeros((0, 0))
_ROWS = {(3,): 3, (6,): 6}  # u's shape: the position task, the pose task
_ndarray = np.ndarray
_pc = time.perf_counter
_Z_STAGES = {STAGE_SOLVED: "solved", STAGE_CENTER: "centre", STAGE_PINNED: "pinned"}


@dataclass(frozen=True)
class GeneralStages:
    """What the last compiled general-form step solved: whether the scaled QP of task scaling
    ran (the first QP left a joint at a bound), and how the strict form's ``z`` stage ended
    (``"solved"`` by daqp, ``"centre"``: its centre ``y = 0`` checked optimal, ``"pinned"``:
    no free direction; ``None``: no ``z`` stage)."""

    scaled_qp: bool
    z_stage: str | None


def _vector(x: object, size: int) -> np.ndarray | None:
    """``x`` if it is a float64 vector of ``size`` entries (else ``None``); the kernels check
    that it is finite."""
    if x.__class__ is not np.ndarray or x.dtype != np.float64 or x.shape != (size,):
        return None
    return x


def _finite(*arrays: np.ndarray | None) -> bool:
    return all(a is None or bool(np.all(np.isfinite(a))) for a in arrays)


def _psd(W: np.ndarray) -> bool:
    """Whether ``W`` is symmetric positive semi-definite (to the general path's tolerances)."""
    return bool(np.allclose(W, W.T)) and float(np.min(np.linalg.eigvalsh(W))) >= -1e-12


def _handle_rows(solvers: list[DaqpDirect]) -> np.ndarray:
    """The ``handles`` of the three daqp workspaces as the rows of one (3, 16) array, each with
    its ``DAQPResult`` in its own row (word 2 is the result's address,
    :class:`~qpik.compiled.daqp_direct.DaqpDirect`): one kernel argument for the three."""
    rows = np.zeros((3, 16), dtype=np.int64)
    for i, solver in enumerate(solvers):
        rows[i] = solver.handles
        rows[i, 2] = rows[i].ctypes.data + 8 * 8
    return rows


class _Space:
    """The fused kernel's buffer ``gws`` for one ``(m, p)``, its daqp workspaces (the
    ``n``-variable QP, the scaled one, the strict ``z`` stage) and their handles."""

    __slots__ = ("gws", "handles", "solvers", "views")

    def __init__(self, gws: np.ndarray, solvers: list[DaqpDirect]) -> None:
        self.gws = gws
        self.solvers = solvers
        self.handles = _handle_rows(solvers)
        self.views = general_views.py_func(gws)

    def store_weight(self, W: np.ndarray) -> bool:
        """Check ``W`` (symmetric positive semi-definite) and keep it with ``W^{1/2}`` (the
        rows the strict ``z`` stage keeps: ``W^{1/2} J``); False if it is not."""
        if not _psd(W):
            return False
        self.views[0][...] = W
        self.views[6][3][...] = weight_sqrt(W)
        self.gws[3] = 1.0
        return True


class GeneralStep:
    """The general-form step of one :class:`~qpik.engine.hot.QPHotPath` (module doc)."""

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
        self._no_G = np.zeros((0, n))
        self._settings = getattr(hot.general_solver, "settings", {})
        self._fused: Any = general_step_kernel() if hot.backend == "daqp-direct" else None
        self._task = task_step_kernel() if self._fused is not None else None
        self._spaces: dict[tuple[int, int], _Space] = {}
        self._last: _Space | None = None
        self._scaled_ran = False
        self._phase1: Any = None  # the relaxation's solver (made on first use)

    def reset(self) -> None:
        for solver in self._solvers.values():
            solver.reset()
        for space in self._spaces.values():
            for daqp in space.solvers:
                daqp.reset()

    @property
    def kernel(self) -> Any:
        """The fused kernel (:func:`~qpik.compiled.general_kernels.general_step_kernel`), or
        ``None`` when the QPs go through :mod:`qpik.solvers`."""
        return self._fused

    def buffers(self, m: int, p: int) -> tuple[np.ndarray, np.ndarray]:
        """The fused kernel's ``gws`` and daqp ``handles`` for ``m`` task rows and ``p`` user
        rows (set up on first use), e.g. to time the kernel alone."""
        space = self._spaces.get((m, p)) or self._space(m, p)
        return space.gws, space.handles

    def last_stages(self) -> GeneralStages:
        """What the last step solved (:class:`GeneralStages`; read it after a step that
        returned a result: a step that returned ``None`` may have stopped anywhere)."""
        space = self._last
        if space is None:
            return GeneralStages(self._scaled_ran, None)
        gws = space.gws
        return GeneralStages(bool(gws[4] != 0.0), _Z_STAGES.get(float(gws[10])))

    def _space(self, m: int, p: int) -> _Space:
        """The fused kernel's buffer and daqp workspaces for ``m`` task rows, ``p`` user rows."""
        n = self.n
        gws = np.zeros(general_size.py_func(n, m, p))
        gws[:7] = n, m, p, 0.0, 0.0, self.eps, self.scale_weight
        gws[8], gws[9] = (1.0 if self.strict else 0.0), self.regularization
        views = general_views.py_func(gws)
        solvers = []
        for P, c, A, lo, hi, x, lam in (views[3], views[4]):
            solvers.append(DaqpDirect(self._settings, P, c, lo, hi, x, lam, A if p else None))
        if self.strict:
            P, c, A, lo, hi, x, lam = views[5]
            solvers.append(DaqpDirect(self._settings, P, c, lo, hi, x, lam, A))
        else:  # the z stage's workspace is never solved: stand-in handles
            solvers.append(solvers[0])
        space = self._spaces[(m, p)] = _Space(gws, solvers)
        return space

    def jacobian(self, rows: int) -> np.ndarray:
        """The task Jacobian of the last state: position (3, n) or pose (6, n) [m/rad, 1]."""
        if rows == 3:
            return self._J
        J6 = self._J6
        J6[:3] = self._J
        J6[3:] = self._axes.T
        return J6

    def step(
        self,
        q: object,
        v_prev: object,
        u: Any,
        z: object = None,
        a_prev: object = None,
        G: object = None,
        h: object = None,
        W: object = None,
        u_scalable: Any = None,
        damping: float | None = None,
        nullspace_gain: float | None = None,
        soft: Any = None,
    ) -> Any:
        """One step, or ``None`` (then the general path runs it). ``u`` (3,) is the position
        task, ``u`` (6,) the pose task (module doc); the rest as
        :meth:`qpik.controller.QPController.step`; ``soft`` which rows of ``G`` are
        relaxable (a bool for all, a (p,) bool array, or ``None``: none). When the box cannot
        meet the rows, the relaxable ones are relaxed as on the general path and the kernel
        runs again (:meth:`_relaxed`).

        What the kernel's signature checks (float64, contiguous, the dimensions) and what it
        checks itself (lengths, finite values, ``λ, k ≥ 0``) is not checked here; a weight
        ``W`` is checked (symmetric positive semi-definite) when it differs from the last one
        that passed.
        """
        t0 = _pc()
        hot = self.hot
        ctrl = hot.controller
        if ctrl.solver is not hot.general_solver or ctrl.limits is not hot.limits:
            return None
        m = _ROWS.get(u.shape) if u.__class__ is _ndarray else None
        if m is None:
            return None
        if u_scalable is None:
            u_s = EMPTY
        elif u_scalable.__class__ is _ndarray and u_scalable.shape == u.shape:
            u_s = u_scalable
        else:
            return None
        if W is None:
            Wm = _NO_W
        elif isinstance(W, _ndarray) and W.shape == (m, m):
            Wm = W
        else:
            return None
        if G is None:
            if h is not None:
                return None
            Gm, hm = self._no_G, EMPTY
        elif h.__class__ is _ndarray and isinstance(G, _ndarray) and G.ndim == 2:
            Gm, hm = G, h
        else:
            return None
        lam = hot.damping if damping is None else damping
        k = hot.gain if nullspace_gain is None else nullspace_gain
        if hot.jerk_auto:  # use_jerk None: the jerk bound applies when a_prev is given
            hot.ws[2] = 0.0 if a_prev is None else 1.0
        if self._fused is None:
            return self._python_step(q, v_prev, u, z, a_prev, lam, k, Wm, u_s, Gm, hm, m, t0)
        space = self._spaces.get((m, Gm.shape[0])) or self._space(m, Gm.shape[0])
        out = np.empty(hot.out_size)
        z = EMPTY if z is None else z
        a_prev = EMPTY if a_prev is None else a_prev
        gws, handles = space.gws, space.handles
        try:
            if u_s is EMPTY and Wm is _NO_W and hm is EMPTY and self._task is not None:
                code = self._task(q, v_prev, u, z, a_prev, lam, k, hot.ws, out, gws, handles)
            else:
                code = self._fused(
                    q, v_prev, u, z, a_prev, u_s, Wm, Gm, hm, lam, k, hot.ws, out, gws, handles
                )
        except TypeError:  # e.g. a strided G: read it contiguous; anything else is not taken
            code = self._call_converted(
                (q, v_prev, u, z, a_prev, u_s, Wm, Gm, hm, lam, k, hot.ws, out, gws, handles)
            )
        if code < 0:
            if code == NEW_WEIGHT:
                if not space.store_weight(Wm):
                    return None  # the general path raises the error
                code = self._call_converted(
                    (q, v_prev, u, z, a_prev, u_s, Wm, Gm, hm, lam, k, hot.ws, out, gws, handles)
                )
            if code < 0:
                if code <= SOLVER_FAILED:
                    space.solvers[min(SOLVER_FAILED - code, 2)].reset()
                if code == SOLVER_FAILED and soft is not None and hm.shape[0]:
                    args = (q, v_prev, u, z, a_prev, u_s, Wm, Gm, hm, lam, k, hot.ws, out, gws)
                    return self._relaxed(args, space, soft, t0)
                return None
        self._last = space
        res = new_instance(HotStepResult)
        d = res.__dict__
        d["v"] = out[: self.n]
        d["status"] = status = STATUSES[code]
        d["scale"] = float(gws[7])
        if status is UNREACHABLE:
            d["unreachable"] = True
        d["solve_time"] = _pc() - t0
        return res

    def _relaxed(self, args: tuple[Any, ...], space: _Space, soft: Any, t0: float) -> Any:
        """The step whose first QP the box and the rows ``G v ≤ h`` left empty (``args`` the
        kernel's, the handles apart), answered as the general path answers it: the relaxable
        rows relaxed to their least violation (:func:`~qpik.engine.results.relax_on_out`) and
        the kernel again, status ``RELAXED``; if daqp still calls that QP empty, the relaxed
        rows' point ``v_safe`` (the general path's fallback), status ``FALLBACK``. ``None``
        when the rows were not the cause, or for any other failure (the general path)."""
        q, v_prev, u, z, a_prev, u_s, Wm, Gm, hm, lam, k, ws, out, gws = args
        n = self.n
        if self._phase1 is None:
            self._phase1 = make_solver("daqp")
        relaxed = relax_on_out(out, n, Gm, hm, soft, self._phase1)
        if relaxed is None:
            return None
        handles = space.handles
        flag = handles[0].view(np.int32)
        flag[EXITFLAG] = UNSET
        try:
            code = self._fused(
                q, v_prev, u, z, a_prev, u_s, Wm, Gm, relaxed.h, lam, k, ws, out, gws, handles
            )
        except TypeError:
            return None
        self._last = space
        res = new_instance(HotStepResult)
        d = res.__dict__
        d["v"] = v = out[:n]
        d["relaxation"] = relaxed.amount
        scale = float(gws[7])
        if code >= 0:
            d["status"] = StepStatus.RELAXED
            d["message"] = relaxed.message
            if STATUSES[code] is UNREACHABLE:
                d["unreachable"] = True
        else:
            exitflag = int(flag[EXITFLAG])
            if code <= SOLVER_FAILED:
                space.solvers[min(SOLVER_FAILED - code, 2)].reset()
            if code != SOLVER_FAILED or exitflag == UNSET:
                return None  # a later stage's failure, or daqp's setup: the general path
            v[:] = relaxed.v_safe
            lo, hi = out[n + 3 : 2 * n + 3], out[2 * n + 3 : 3 * n + 3]
            out[6 * n + 3 : 7 * n + 3] = (v <= lo + ACTIVE_TOL) | (v >= hi - ACTIVE_TOL)
            scale = 1.0 if u_s is EMPTY else 0.0
            d["status"] = StepStatus.FALLBACK
            d["message"] = f"{relaxed.message}; daqp exitflag {exitflag}"
            d["levels_solved"] = 0
            if float(out[7 * n + 4]) < UNREACHABLE_RATIO:
                d["unreachable"] = True
        d["scale"] = scale
        d["solve_time"] = _pc() - t0
        return res

    def _call_converted(self, args: tuple[Any, ...]) -> int:
        """The kernel on ``args`` with the arrays ``u_s``, ``W``, ``G``, ``h`` made contiguous
        and ``λ``, ``k`` made floats; :data:`~qpik.compiled.step_kernels.BAD_INPUT` if it
        still does not take them."""
        a = list(args)
        try:
            a[5:9] = [np.ascontiguousarray(x) if isinstance(x, _ndarray) else x for x in a[5:9]]
            a[9:11] = float(a[9]), float(a[10])
            return int(self._fused(*a))
        except (TypeError, ValueError):
            return BAD_INPUT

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

    def _python_step(self, q, v_prev, u, z, a_prev, lam, k, Wm, u_s, Gm, hm, m, t0):
        """The step with the QPs through :mod:`qpik.solvers` (daqp's C routines not bound)."""
        n = self.n
        if self.strict or not (0.0 <= lam < np.inf and 0.0 <= k < np.inf):
            return None  # the strict cascade is compiled with daqp's C routines only
        scaled, rows = u_s is not EMPTY, Gm is not self._no_G
        u, u_s = _vector(u, m), (_vector(u_s, m) if scaled else None)
        Gm, hm = (Gm, _vector(hm, Gm.shape[0])) if rows else (None, None)
        if u is None or (scaled and u_s is None) or (rows and hm is None):
            return None
        if Gm is not None and (Gm.dtype != np.float64 or Gm.shape[1] != n):
            return None
        if Wm is not _NO_W and (Wm.dtype != np.float64 or not _finite(Wm) or not _psd(Wm)):
            return None
        if not _finite(u, u_s, Gm, hm):
            return None
        out = np.empty(self.hot.out_size)
        try:
            code = state_kernel(
                q, v_prev, EMPTY if z is None else z, EMPTY if a_prev is None else a_prev,
                float(k), self.hot.ws, out,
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
        self._scaled_ran = False
        if u_s is not None and np.any((x <= lo + ACTIVE_TOL) | (x >= hi - ACTIVE_TOL)):
            Ps, cs = self._Ps, self._cs
            weighted_qp_kernel(J, u, self._z, self.eps, Wm, u_s, self.scale_weight, Ps, cs)
            Gs = None if Gm is None else np.hstack([Gm, np.zeros((Gm.shape[0], 1))])
            lbs, ubs = np.append(lo, 0.0), np.append(hi, 1.0)
            xs = self._solve("s", QP(Ps, cs, lbs, ubs, Gs, hm))
            if xs is None:
                return None
            x, s = np.ascontiguousarray(xs[:n]), min(max(float(xs[n]), 0.0), 1.0)
            self._scaled_ran = True
        code = finish_kernel(x, lo, hi, v, active, ratio)
        if code < 0:
            return None
        if code == STATUS_OPTIMAL and s < 1.0 - 1e-9:
            code = STATUS_BOUND_LIMITED
        res = new_instance(HotStepResult)
        d = res.__dict__
        d["v"] = v
        d["status"] = status = STATUSES[code]
        d["scale"] = s
        if status is UNREACHABLE:
            d["unreachable"] = True
        d["solve_time"] = _pc() - t0
        return res
