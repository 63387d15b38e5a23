"""The other solvers of the hot path, on the kernels' buffers.

``daqp.Model`` (when :class:`~qpik.compiled.daqp_direct.DaqpDirect` is not available), a
persistent ``proxqp.dense.QP`` and a set-up ``osqp.OSQP``, each with the general solver's
settings (:mod:`qpik.solvers`). ``solve(P, c, lo, hi)`` returns the solution or ``None``.

proxqp's and osqp's points are polished onto their exact active set, as the general path's
answers are (:func:`qpik.solvers.polish`), by the compiled kernel itself on the kernels'
buffers (:func:`box_polish_kernel`, which runs
:func:`~qpik.compiled.polish_kernels.polish_kernel`). A solved point the polish cannot certify
is replaced by daqp's exact answer of the same QP, as on the general path
(:func:`qpik.solvers.backends.exact_answer`); the solver's own point is kept only when daqp
has none.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from ..compiled.jit import COMPILE_ERRORS, entry, jit
from ..compiled.polish_kernels import POLISHED, polish_kernel
from ..solvers import QP, DaqpSolver, OsqpSolver, ProxqpSolver, polish
from ..solvers.backends import exact_answer, fresh_proximal


@jit()
def _box_polish(P, c, lb, ub, x, y_box, x_out):
    n = x.shape[0]
    none = np.empty(0)
    y_out = np.empty(n)
    state = np.empty(n, dtype=np.int8)
    info = np.empty(1, dtype=np.int64)
    G = np.empty((0, n))
    return polish_kernel(
        P, c, lb, ub, G, none, none, x, y_box, none, 2 * n + 2, x_out, y_out, state, info
    )


_A = "float64[::1]"
BOX_POLISH_SIG = f"int64(float64[:, ::1], {_A}, {_A}, {_A}, {_A}, {_A}, {_A})"


@functools.cache
def box_polish_kernel() -> Any:
    """``box_polish(P, c, lb, ub, x, y_box, x_out)``: :func:`polish_kernel` of the box-only QP
    (``P`` (n, n), the rest (n,), default limit ``2 n + 2``), compiled with an explicit
    signature (another argument type raises ``TypeError``); writes the polished point (or
    ``x``) to ``x_out`` and returns the outcome code. ``None`` if it does not compile here."""
    before = len(COMPILE_ERRORS)
    kernel = entry(BOX_POLISH_SIG)(_box_polish.py_func)
    if len(COMPILE_ERRORS) > before:  # not fatal: the adapters polish through qpik.solvers
        del COMPILE_ERRORS[before:]
        return None
    return kernel


class DaqpModel:
    """``daqp.Model`` on the kernel's buffers (when :class:`DaqpDirect` is not available)."""

    def __init__(self, general: DaqpSolver, n: int) -> None:
        import daqp  # installed: ``general`` imported it

        self._daqp = daqp
        self.settings = dict(general.settings)
        self.n = n
        self._model: Any = None

    def reset(self) -> None:
        self._model = None

    def solve(self, P: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Any:
        if self._model is None:
            model = self._daqp.Model()
            if model.setup(P, c, np.zeros((0, self.n)), hi, lo)[0] < 0:
                return None
            settings = model.settings
            settings.update(self.settings)
            model.settings = settings
            self._model = model
        else:
            self._model.update(H=P, f=c, bupper=hi, blower=lo)
        x, _fval, exitflag, _info = self._model.solve()
        return x if exitflag >= 1 else None


class BoxPolish:
    """The polish of a box-only QP's point into a buffer (compiled; :func:`qpik.solvers.polish`
    if the kernel does not compile here)."""

    def __init__(self, n: int) -> None:
        self.x = np.empty(n)
        self._kernel = box_polish_kernel()

    def __call__(
        self, P: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: Any, y: Any
    ) -> np.ndarray | None:
        """The polished point of ``min ½ xᵀPx + cᵀx, lo ≤ x ≤ hi`` from the solver's ``x``
        and multipliers ``y`` (n,) (not used if of another length), or ``None`` if the polish
        cannot certify it. The point lives in :attr:`x` until the next call."""
        if self._kernel is None:
            pol = polish((P, c, lo, hi), x, y_box=y)
            return pol.x if pol.success else None
        code = self._kernel(P, c, lo, hi, x, y, self.x)
        return self.x if code == POLISHED else None


def _uncertified(P: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: Any) -> Any:
    """The answer for a solved point ``x`` the polish cannot certify: daqp's exact answer of
    the box QP (:func:`~qpik.solvers.backends.exact_answer`), else ``x``."""
    exact = exact_answer(QP(P, c, lo, hi))
    return x if exact is None else exact.x


class Proxqp:
    """A persistent ``proxqp.dense.QP`` with box constraints, as :class:`ProxqpSolver`."""

    def __init__(self, general: ProxqpSolver, n: int) -> None:
        from proxsuite import proxqp  # installed: ``general`` imported it

        self._proxqp = proxqp
        self._general = general
        self.options = dict(general.options)
        self.n = n
        self._qp: Any = None
        self._solved = proxqp.QPSolverOutput.PROXQP_SOLVED
        self._polish = BoxPolish(n)

    def reset(self) -> None:
        self._qp = None

    def solve(self, P: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Any:
        if self._qp is None:
            qp = self._proxqp.dense.QP(self.n, 0, 0, True)
            self._general.configure(qp.settings)
            qp.init(P, c, None, None, None, None, None, lo, hi)
            self._qp = qp
        else:
            self._qp.update(H=P, g=c, l_box=lo, u_box=hi, **fresh_proximal(self._qp.settings))
        self._qp.solve()
        results = self._qp.results
        polished = self._polish(P, c, lo, hi, results.x, results.z)
        if polished is not None:
            return polished
        if results.info.status != self._solved:
            return None
        return _uncertified(P, c, lo, hi, results.x)


class Osqp:
    """A set-up ``osqp.OSQP`` (``A = I``) updated in place, as :class:`OsqpSolver`; the CSC
    values of ``P``'s upper triangle come from the kernel (``px``)."""

    def __init__(self, general: OsqpSolver, n: int, px: np.ndarray) -> None:
        import osqp  # installed: ``general`` imported them
        from scipy import sparse

        self._osqp = osqp
        self._sparse = sparse
        self.options = dict(general.options)
        self.n = n
        self._px = px
        self._solver: Any = None
        self._polish = BoxPolish(n)

    def reset(self) -> None:
        self._solver = None

    def solve(self, P: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Any:
        if self._solver is None:
            sp = self._sparse
            solver = self._osqp.OSQP()
            solver.setup(
                P=sp.csc_matrix(np.triu(np.ones((self.n, self.n)))),
                q=c,
                A=sp.identity(self.n, format="csc"),
                l=lo,
                u=hi,
                **self.options,
            )
            self._solver = solver._solver  # the compiled solver: no per-call Python wrapping
            self._keep = solver
        else:
            self._solver.update_data_vec(q=c, l=lo, u=hi)
        self._solver.update_data_mat(P_x=self._px, P_i=None, A_x=None, A_i=None)
        self._solver.solve()
        sol = self._solver.solution
        polished = self._polish(P, c, lo, hi, sol.x, sol.y)
        if polished is not None:
            return polished
        info = self._solver.info
        status = str(info.status).lower()
        if "solved" not in status or "inaccurate" in status:
            return None
        return _uncertified(P, c, lo, hi, sol.x)
