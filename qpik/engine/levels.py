r"""The tasks form's cascade compiled: :class:`LevelsStep` runs the weighted level or the strict
levels of one step in :mod:`qpik.compiled.levels_kernels`.

The controller evaluates the tasks (:func:`qpik.hierarchy.evaluate_levels`), the limit rows and
the joint box as on the general path, then hands the stacked level rows, ``z``, the rows and
the box to :meth:`LevelsStep.solve`, which returns the :class:`~qpik.hierarchy.CascadeResult`
of :meth:`qpik.hierarchy.Cascade.weighted` / :meth:`~qpik.hierarchy.Cascade.strict`:

* with daqp's C routines bound (:mod:`qpik.compiled.daqp_direct`, the controller's daqp
  settings), the whole cascade is one kernel call (:func:`~qpik.compiled.levels_kernels.
  levels_daqp`) on a buffer and daqp workspaces cached per shape (level rows, limit rows,
  number of stages, scalable part);
* with any other solver, the kernel assembles each stage's QP
  (:func:`~qpik.compiled.levels_kernels.levels_advance`) and the solver of
  :mod:`qpik.solvers` (one instance per stage, made as the controller makes its own) solves
  it from Python: the QP of :func:`qpik.qp.level_qp`, without the numpy assembly.

It returns ``None`` (the general cascade then runs the step) whenever a solver fails or returns
an unusable point, for a step without rows, and for inputs the compiled signature does not take;
the controller keeps the general cascade for a replaced solver.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..bounds import JointBox, jerk_bound_on
from ..compiled import daqp_direct
from ..compiled.box import joint_box_kernel
from ..compiled.daqp_direct import DaqpDirect, direct_verified
from ..compiled.jit import COMPILE_ERRORS, HAVE_NUMBA
from ..compiled.levels_kernels import (
    DIMS,
    DONE,
    FAILED_QP,
    K_,
    M0_,
    M_,
    N_,
    P_,
    PHASE,
    QP_INDEX,
    ROWS,
    SCALE,
    SOLVE,
    SOLVED,
    STAGES,
    START,
    levels_advance,
    levels_daqp,
    levels_size,
    qp_views,
    scratch_views,
)
from ..hierarchy import CascadeResult
from ..qp import LevelRows
from ..solvers import ACCURATE_OPTIONS, QP, DaqpSolver, QPSolver, make_solver

#: ``run(solver, qp) -> (x or None, message)``
Runner = Callable[[QPSolver, QP], "tuple[np.ndarray | None, str]"]
#: shapes (level sizes, limit rows, stages, ...) whose buffers and workspaces are kept
MAX_SHAPES = 16
_EMPTY = np.zeros(0)
_NO_W = np.zeros((0, 0))
_NO_G: dict[int, np.ndarray] = {}  # (0, n) rows by n
_F64 = np.dtype(np.float64)


def _c(x: np.ndarray) -> np.ndarray:
    """``x`` as a C-contiguous float64 array (no copy when it is one)."""
    if x.dtype is _F64 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(x, dtype=float)


class LevelSpace:
    """The buffer of one shape (level sizes, weighted levels, limit rows, stages, scalable
    part) and, on the daqp route, one daqp workspace per QP block."""

    def __init__(
        self, n: int, sizes: tuple[int, ...], weighted: tuple[bool, ...], p: int, stages: int,
        daqp: Any,
    ) -> None:  # fmt: skip
        m, m0 = sum(sizes), sizes[0]
        ws = np.zeros(levels_size.py_func(n, p, stages, m, m0))
        ws[N_], ws[P_], ws[STAGES], ws[M_], ws[M0_] = n, p, stages, m, m0
        ws[K_] = len(sizes)
        self.ws = ws
        self.v_bar = scratch_views.py_func(ws)[2]
        self.offsets = np.zeros(len(sizes) + 1, dtype=np.int64)
        np.cumsum(sizes, out=self.offsets[1:])
        self.wflags = np.array(weighted, dtype=np.int64)
        self.directs: list[DaqpDirect] = []
        self.handles = np.zeros((0, 16), dtype=np.int64)
        if daqp is None:
            return
        for index in range(2 + stages):
            P, c, A, lo, hi, x, lam = qp_views.py_func(ws, index)
            self.directs.append(DaqpDirect(daqp, P, c, lo, hi, x, lam, A if A.shape[0] else None))
        handles = np.zeros((len(self.directs), 16), dtype=np.int64)
        for i, direct in enumerate(self.directs):  # DAQPResult inside this array's rows
            handles[i] = direct.handles
            handles[i, 2] = handles[i].ctypes.data + 8 * 8
        self.handles = handles

    def reset(self, index: int | None = None) -> None:
        for i, direct in enumerate(self.directs):
            if index is None or i == index:
                direct.reset()


class LevelsStep:
    """The compiled cascade of one :class:`~qpik.controller.QPController` (module doc).

    Attributes
    ----------
    backend : str
        ``"daqp-direct"`` or the name of the solver the stages go to.
    answered : int
        Steps this path answered (the others went to the general cascade).
    """

    def __init__(self, controller: Any, run: Runner, direct: bool) -> None:
        cfg = controller.config
        self._run = run
        self.solver = controller.solver  # the solver this path stands in for
        self._direct = direct
        self._advance: Any = None
        self._daqp: Any = None
        self._compiled = False
        self._settings = dict(self.solver.settings) if direct else None
        self._make = lambda: make_solver(cfg.solver, cfg.solver_options, fast=cfg.fast_path)
        self._solvers: dict[int, QPSolver] = {}
        self._spaces: dict[tuple[Any, ...], LevelSpace] = {}
        self._params = np.array([0.0, float(cfg.strict_regularization), float(cfg.scale_weight), 0])
        self.backend = "daqp-direct" if direct else self.solver.name
        self.answered = 0
        self._limits: tuple[Any, bool, np.ndarray] | None = None

    @classmethod
    def for_controller(cls, controller: Any, run: Runner) -> LevelsStep | None:
        """The path for ``controller`` when the kernels run compiled here (numba), else
        ``None``; ``run(solver, qp) -> (x or None, message)`` solves a stage on the route
        without daqp's C routines (the controller's guarded solve). The kernels are compiled on
        the first step that needs them."""
        if not HAVE_NUMBA or COMPILE_ERRORS:
            return None
        solver = controller.solver
        direct = (
            isinstance(solver, DaqpSolver)
            and set(solver.settings) <= set(DaqpDirect.SETTINGS_NAMES)
            and daqp_direct.direct_available()
            and direct_verified(ACCURATE_OPTIONS["daqp"])
        )
        return cls(controller, run, direct)

    def _kernels(self) -> bool:
        """Compile the kernels on first use; whether the stage kernel is there."""
        if not self._compiled:
            self._compiled = True
            # the stage kernel only for the route that runs it (one kernel with daqp)
            self._daqp = levels_daqp() if self._direct else None
            if self._daqp is None:  # the stages go to the solver from Python
                self._settings, self.backend = None, self.solver.name
                self._advance = levels_advance()
        return self._daqp is not None or self._advance is not None

    def box(
        self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None, limits: Any,
        dt: float, use_jerk: bool | None,
    ) -> JointBox:  # fmt: skip
        """:func:`qpik.bounds.joint_box` of these inputs, joint by joint in the compiled
        :func:`~qpik.compiled.box.joint_box_kernel` (the same formulas)."""
        jerk = jerk_bound_on(use_jerk, limits, a_prev)
        if self._limits is None or self._limits[0] is not limits or self._limits[1] != jerk:
            n = limits.q_min.shape[0]
            j_max = limits.j_max if jerk else np.full(n, np.inf)
            lim = np.zeros((6, n))
            lim[0], lim[1], lim[2], lim[3], lim[4] = (
                limits.q_min,
                limits.q_max,
                limits.v_max,
                limits.a_max,
                j_max,
            )
            self._limits = (limits, jerk, lim)
        lim = self._limits[2]
        n = lim.shape[1]
        lo, hi, lo_src, hi_src, relaxed = (np.empty(n) for _ in range(5))
        a0 = _EMPTY if a_prev is None else _c(a_prev)
        q, v_prev, dt = _c(q), _c(v_prev), float(dt)
        joint_box_kernel(q, v_prev, a0, dt, jerk, lim, lo, hi, lo_src, hi_src, relaxed)
        return JointBox(
            lo, hi, lo_src.astype(np.int8), hi_src.astype(np.int8), relaxed.astype(bool)
        )

    @property
    def daqp_settings(self) -> dict[str, Any] | None:
        """The daqp settings of the route with daqp's C routines (``None``: another route)."""
        return self._settings

    def reset(self) -> None:
        """Forget the workspaces and warm starts."""
        for space in self._spaces.values():
            space.reset()
        for solver in self._solvers.values():
            solver.reset()

    def solve(
        self,
        levels: Sequence[LevelRows],
        z: np.ndarray | None,
        box: JointBox,
        G: np.ndarray | None,
        h: np.ndarray | None,
        h_lo: np.ndarray | None,
        damping: float,
        strict: bool,
    ) -> CascadeResult | None:
        """:meth:`~qpik.hierarchy.Cascade.strict` (``strict``) or
        :meth:`~qpik.hierarchy.Cascade.weighted` (one level, ``z`` (n,), ``damping`` λ [m]) of
        these inputs, or ``None`` (module doc)."""
        if not levels or (not strict and len(levels) != 1) or not self._kernels():
            return None
        n = box.lo.shape[0]
        first = levels[0]
        single = len(levels) == 1
        A = _c(first.A) if single else _c(np.concatenate([r.A for r in levels]))
        b = _c(first.b) if single else _c(np.concatenate([r.b for r in levels]))
        sizes = tuple(r.A.shape[0] for r in levels)
        weighted = tuple(r.W is not None for r in levels)
        u_s = _EMPTY if first.scalable is None else _c(first.scalable)
        p = 0 if G is None or h is None else G.shape[0]
        stages = len(levels) - 1 + (z is not None) if strict else 0
        key = (sizes, weighted, p, stages, u_s.shape[0])
        space = self._spaces.get(key)
        if space is None:
            if len(self._spaces) >= MAX_SHAPES:  # the oldest shape goes (its workspaces freed)
                del self._spaces[next(iter(self._spaces))]
            space = self._spaces[key] = LevelSpace(n, sizes, weighted, p, stages, self._settings)
        kept, W = A, _NO_W
        if any(weighted):
            kept = _c(np.concatenate([r.kept for r in levels]))
            W = np.zeros((A.shape[0], A.shape[0]))
            for k, r in enumerate(levels):
                if r.W is not None:
                    o, e = space.offsets[k], space.offsets[k + 1]
                    W[o:e, o:e] = r.W
        zz = _EMPTY if z is None else _c(z)
        g = _NO_G.get(n) if p == 0 or G is None else _c(G)  # p > 0: G and h are given
        if g is None:
            g = _NO_G[n] = np.zeros((0, n))
        hu = _EMPTY if p == 0 or h is None else _c(h)
        hl = _EMPTY if p == 0 or h_lo is None else _c(h_lo)
        ws = space.ws
        ws[PHASE] = START
        params = self._params
        params[0], params[3] = float(damping), 1.0 if strict else 0.0
        lo, hi = _c(box.lo), _c(box.hi)
        args = (A, b, kept, W, space.offsets, space.wflags, u_s, zz, g, hu, hl, lo, hi, params, ws)
        try:
            if self._daqp is not None:
                code = self._daqp(*args, space.handles)
            else:
                code = self._python_route(args, G, h, h_lo)
        except TypeError:  # an argument the compiled signature does not take
            return None
        if code != DONE:
            if code is not None and self._daqp is not None:
                space.reset(int(ws[FAILED_QP]))
            return None
        self.answered += 1
        return CascadeResult(space.v_bar.copy(), float(ws[SCALE]), "", False, int(ws[SOLVED]))

    def _python_route(
        self,
        args: tuple[Any, ...],
        G: np.ndarray | None,
        h: np.ndarray | None,
        h_lo: np.ndarray | None,
    ) -> int | None:
        """The stages assembled by the kernel, each solved by a :mod:`qpik.solvers` solver
        (its QP is :func:`qpik.qp.level_qp`'s); ``None`` when one fails."""
        ws = args[-1]
        advance = self._advance
        while True:
            code = advance(*args)
            if code != SOLVE:
                return int(code)
            index, d, live = int(ws[QP_INDEX]), int(ws[DIMS]), int(ws[ROWS])
            P, c, A, lo, hi, x, _lam = qp_views.py_func(ws, index)
            n = int(ws[N_])
            if index == 0:
                qp = QP(P, c, lo[:n], hi[:n], G, h, h_lo)
            elif index == 1:
                rows = None if G is None else A
                qp = QP(P, c, lo[: n + 1], hi[: n + 1], rows, h, h_lo)
            else:
                qp = QP(
                    np.ascontiguousarray(P[:d, :d]), c[:d], lo[:d], hi[:d],
                    np.ascontiguousarray(A[:live, :d]), hi[n : n + live], lo[n : n + live],
                )  # fmt: skip
            solver = self._solvers.get(index)
            if solver is None:
                solver = self._solvers[index] = self._make()
            sol, _message = self._run(solver, qp)
            if sol is None:
                return None
            x[: sol.shape[0]] = sol
