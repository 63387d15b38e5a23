"""The hot steps of the controllers: a fused kernel call and one result object.

:class:`QPHotPath` and :class:`DLSHotPath` own the persistent workspace of a controller and
run its step in the kernels of :mod:`qpik.compiled.step_kernels` (daqp in the same kernel when
:class:`~qpik.compiled.daqp_direct.DaqpDirect` is available, else a solver adapter of
:mod:`qpik.engine.adapters` on the kernel's buffers). ``step`` returns ``None`` whenever the
general path has to run the step instead. Results are :class:`HotStepResult` instances whose
array fields live in one buffer per step. Like the solvers' warm starts, a hot path's buffers
belong to its controller: use one controller per thread.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..bounds import jerk_bound_on
from ..compiled import daqp_direct, step_kernels
from ..compiled.chain_arrays import DHArrays, TreeArrays
from ..compiled.daqp_direct import DaqpDirect
from ..compiled.qp_kernels import PRESSED_TOL
from ..compiled.step_kernels import (
    EMPTY,
    OK,
    SOLVER_FAILED,
    workspace_size_kernel,
    workspace_views,
)
from .adapters import DaqpModel, Osqp, Proxqp
from .results import STATUSES, UNREACHABLE, DLSStepResult, HotStepResult, build_result, new_instance

_pc = time.perf_counter
_empty = np.empty

# =========================================================================== the hot paths
RobotArrays = DHArrays | TreeArrays
"""The packed robot of a hot path: a DH chain or a serial chain of a kinematic tree."""


class _HotBase:
    def __init__(self, controller: Any, arrays: RobotArrays | None = None) -> None:
        robot, cfg, limits = controller.robot, controller.config, controller.limits
        n = robot.n
        self.controller = controller
        self.limits = limits
        self.n = n
        self.damping = float(cfg.damping)
        self.gain = float(cfg.nullspace_gain)
        self.out_size = 7 * n + 6
        ws = np.zeros(workspace_size_kernel.py_func(n))
        ws[0], ws[1] = n, cfg.dt
        # the jerk flag: fixed, or (use_jerk None) set per step from a_prev (jerk_bound_on)
        mode = getattr(cfg, "use_jerk", False)
        #: the jerk flag ``ws[2]`` follows each step's ``a_prev`` (``use_jerk`` None)
        self.jerk_auto = mode is None and limits.j_max is not None
        ws[2] = 1.0 if jerk_bound_on(mode, limits, None) else 0.0
        arrays = DHArrays.from_chain(robot) if arrays is None else arrays
        ws[3] = arrays.kind
        params, _kin, lim, *_ = workspace_views.py_func(ws)
        packed = arrays.packed()
        params[: packed.shape[0]] = packed
        lim[0], lim[1], lim[2], lim[3] = limits.q_min, limits.q_max, limits.v_max, limits.a_max
        lim[4] = limits.j_max if limits.j_max is not None else np.inf
        lim[5] = np.minimum(limits.a_max * cfg.dt * cfg.dt, PRESSED_TOL)
        self.ws = ws


class QPHotPath(_HotBase):
    """The fused step of :class:`~qpik.controller.QPController` (module doc).

    Built by :func:`qp_hot_path`; :meth:`step` returns ``None`` whenever the general path has
    to run the step instead. ``arrays`` is the robot's packed kinematics
    (:func:`qpik.hotpath.robot_arrays`; default: ``controller.robot`` read as a DH chain).
    """

    def __init__(
        self,
        controller: Any,
        make_solver: Callable[[QPHotPath], Any],
        arrays: RobotArrays | None = None,
    ) -> None:
        super().__init__(controller, arrays)
        self.general_solver = controller.solver
        # ``px``: the upper triangle of the QP's ``P``, column by column (osqp's ``P_x``), which
        # the osqp adapter reads
        _, _, _, _, self._P, self._c, self._lo, self._hi, self.px = workspace_views.py_func(self.ws)
        self.solver = make_solver(self)
        self._direct = isinstance(self.solver, DaqpDirect)
        self._handles = self.solver.handles if self._direct else None
        self._fused: Any = None  # the fused daqp kernel, compiled on the first step (_fuse)
        self._general: Any = None
        #: the strict priority: only :meth:`step_general` answers (the two-stage cascade)
        self.strict = controller.config.priority == "strict"

    @property
    def backend(self) -> str:
        """``"daqp-direct"``, ``"daqp-model"``, ``"proxqp"`` or ``"osqp"``."""
        if self._direct:
            return "daqp-direct"
        return {DaqpModel: "daqp-model", Proxqp: "proxqp", Osqp: "osqp"}[type(self.solver)]

    def reset(self) -> None:
        """Forget the solvers' workspaces and warm starts."""
        self.solver.reset()
        if self._general is not None:
            self._general.reset()

    def step_general(
        self,
        q: object,
        v_prev: object,
        u: object,
        z: object = None,
        a_prev: object = None,
        G: object = None,
        h: object = None,
        W: object = None,
        u_scalable: object = None,
        damping: float | None = None,
        nullspace_gain: float | None = None,
        soft: object = None,
    ) -> HotStepResult | None:
        """The general QP forms (:mod:`qpik.engine.general`): ``u`` (3,) position or (6,)
        pose task, optional ``W`` (m, m), ``G`` (p, n) / ``h`` (p,) (``soft``: which rows are
        relaxable), ``u_scalable`` (m,); ``None`` when the general path has to run the step.

        The first call sets the general step up; this name is then bound to its
        :meth:`~qpik.engine.general.GeneralStep.step` (no call in between). The parameters
        may be given by position, in this order (the controller does: no keyword matching)."""
        general = self._general_step()
        return general.step(
            q, v_prev, u, z, a_prev, G, h, W, u_scalable, damping, nullspace_gain, soft
        )

    def _general_step(self) -> Any:
        if self._general is None:
            from .general import GeneralStep

            self._general = GeneralStep(self)
            # the bound method as an instance attribute from now on (one call less per step)
            self.__dict__["step_general"] = self._general.step
        return self._general

    def general_stages(self) -> Any:
        """What the last general-form step solved
        (:class:`~qpik.engine.general.GeneralStages`: the scaled QP, the ``z`` stage)."""
        return self._general_step().last_stages()

    def step(
        self,
        q: object,
        v_prev: object,
        u: object,
        z: object,
        a_prev: object,
        damping: object,
        nullspace_gain: object,
    ) -> HotStepResult | None:
        """One step (arguments as :meth:`QPController.step`), or ``None``.

        The arguments are checked by the kernels' signatures (C-contiguous float64 vectors,
        anything else raises ``TypeError`` there) and by the kernels (lengths, finite values).
        """
        t0 = _pc()
        ctrl = self.controller
        if self.strict or ctrl.solver is not self.general_solver or ctrl.limits is not self.limits:
            return None
        out = _empty(self.out_size)
        z = EMPTY if z is None else z
        if self.jerk_auto:
            self.ws[2] = 0.0 if a_prev is None else 1.0
        a_prev = EMPTY if a_prev is None else a_prev
        lam = self.damping if damping is None else damping
        k = self.gain if nullspace_gain is None else nullspace_gain
        handles = self._handles
        try:
            if handles is not None and (self._fused is not None or self._fuse()):
                code = self._fused(q, v_prev, u, z, a_prev, lam, k, self.ws, out, handles)
            else:
                code = self._build_and_solve(q, v_prev, u, z, a_prev, lam, k, out)
        except TypeError:  # an argument the compiled signature does not take (list, read-only...)
            return None
        if code < 0:
            if code == SOLVER_FAILED:
                self.solver.reset()
            return None
        res = new_instance(HotStepResult)  # build_result inlined: this is the hot path
        d = res.__dict__
        d["v"] = out[: self.n]
        d["status"] = status = STATUSES[code]
        if status is UNREACHABLE:
            d["unreachable"] = True
        d["solve_time"] = _pc() - t0
        return res

    def _fuse(self) -> bool:
        """Compile the fused daqp kernel (first u-form step); where it does not compile, the
        step goes to ``daqp.Model`` between the build and finish kernels from now on."""
        self._fused = daqp_direct.qp_daqp_kernel
        if self._fused is None:
            self.solver = DaqpModel(self.general_solver, self.n)
            self._direct, self._handles = False, None
        return self._fused is not None

    def _build_and_solve(self, q, v_prev, u, z, a_prev, lam, k, out):
        """The step with a solver adapter (:mod:`qpik.engine.adapters`) between the build
        and the finish kernels: a status index or a negative code."""
        code = step_kernels.qp_build_kernel(q, v_prev, u, z, a_prev, lam, k, self.ws, out)
        if code != OK:
            return code
        try:
            xs = self.solver.solve(self._P, self._c, self._lo, self._hi)
        except Exception:  # a solver fault: the general path decides (fallback)
            return SOLVER_FAILED
        if xs is None:
            return SOLVER_FAILED
        xs = np.ascontiguousarray(xs, dtype=float)
        return step_kernels.qp_finish_kernel(xs, True, out, self.n)


class DLSHotPath(_HotBase):
    """The closed-form step of :class:`~qpik.controller.DLSController` in one kernel
    (``arrays`` as :class:`QPHotPath`)."""

    def step(
        self,
        q: object,
        v_prev: object,
        u: object,
        z: object,
        a_prev: object,
        damping: object,
        nullspace_gain: object,
    ) -> HotStepResult | None:
        """One step (arguments as :meth:`DLSController.step`), or ``None``."""
        t0 = time.perf_counter()
        if self.controller.limits is not self.limits:
            return None
        out = np.empty(self.out_size)
        z = EMPTY if z is None else z
        lam = self.damping if damping is None else damping
        k = self.gain if nullspace_gain is None else nullspace_gain
        try:
            code = step_kernels.dls_hot_kernel(q, v_prev, u, z, lam, k, self.ws, out)
        except TypeError:
            return None
        if code < 0:
            return None
        return build_result(DLSStepResult, out, self.n, code, t0)
