"""QP solvers chosen by name.

Every solver that :mod:`qpsolvers` has installed works through ``qpsolvers.solve_problem``.
``daqp``, ``proxqp`` and ``osqp`` also have a *fast path* that keeps the solver's workspace
between steps and warm-starts it (a ``daqp.Model`` updated in place, a
``proxsuite.proxqp.dense.QP`` with ``update``, a set-up ``osqp.OSQP`` with ``update``).

The problem is always ``min ½ xᵀPx + cᵀx  s.t.  lb ≤ x ≤ ub,  G x ≤ h`` with box bounds passed as
box bounds. Default options are tight enough that, on qpik's (scaled) IK QP, every supported
solver agrees with the closed form to 1e-6 rad/s when no bound is active (docs/design.md §4); user
``solver_options`` override them.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .errors import SolverNotFoundError

#: pip extra that installs each solver qpik knows about.
SOLVER_EXTRAS = {
    "daqp": "qpik (core dependency)",
    "osqp": "qpik (core dependency)",
    "proxqp": "qpik (core dependency)",
    "quadprog": "qpik[quadprog]",
    "clarabel": "qpik[clarabel]",
    "piqp": "qpik[piqp]",
}

#: qpsolvers keyword options that make each solver accurate on the IK QP.
ACCURATE_OPTIONS: dict[str, dict[str, Any]] = {
    "daqp": {"primal_tol": 1e-12, "dual_tol": 1e-12},
    "osqp": {
        "eps_abs": 1e-13,
        "eps_rel": 1e-13,
        "polishing": False,  # osqp 1.x prints a line per solve when polishing finds nothing
        "max_iter": 20000,
        "verbose": False,
    },
    "proxqp": {"eps_abs": 1e-14, "eps_rel": 0.0},
    "clarabel": {
        "tol_gap_abs": 1e-11,
        "tol_gap_rel": 1e-11,
        "tol_feas": 1e-11,
        "tol_ktratio": 1e-9,
        "verbose": False,
    },
    "piqp": {
        "eps_abs": 1e-12,
        "eps_rel": 1e-12,
        "eps_duality_gap_abs": 1e-12,
        "eps_duality_gap_rel": 1e-12,
        "verbose": False,
    },
    "quadprog": {},
}


@dataclass(frozen=True)
class QP:
    """``min ½ xᵀPx + cᵀx`` s.t. ``lb ≤ x ≤ ub`` and ``h_lo ≤ G x ≤ h``.

    ``G``/``h`` may be None; ``h_lo`` None means ``-inf`` (one-sided rows). Two-sided rows go to
    solvers that take them natively (daqp, proxqp, osqp); others get ``[G; -G]``.
    """

    P: np.ndarray
    c: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    G: np.ndarray | None = None
    h: np.ndarray | None = None
    h_lo: np.ndarray | None = None

    def one_sided(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``(G, h)`` with two-sided rows split into ``G x ≤ h`` and ``-G x ≤ -h_lo``."""
        if self.G is None or self.h_lo is None:
            return self.G, self.h
        return np.vstack([self.G, -self.G]), np.concatenate([self.h, -self.h_lo])  # type: ignore[list-item]

    def row_lower(self) -> np.ndarray:
        """Lower bounds of the rows (``-inf`` where one-sided)."""
        p = self.n_ineq
        return np.full(p, -np.inf) if self.h_lo is None else self.h_lo

    @property
    def n(self) -> int:
        """Number of decision variables."""
        return int(self.c.shape[0])

    @property
    def n_ineq(self) -> int:
        """Number of general inequality rows."""
        return 0 if self.G is None else int(self.G.shape[0])


@dataclass(frozen=True)
class QPOutcome:
    """What a solver returned: ``x`` (None if nothing usable) and whether it reports success."""

    x: np.ndarray | None
    found: bool
    message: str = ""


class QPSolver(Protocol):
    """A named solver that may keep state (workspace, warm start) between calls."""

    name: str

    def solve(self, qp: QP) -> QPOutcome:
        """Solve ``qp``; never raises for numerical failure (returns ``found=False``)."""
        ...

    def reset(self) -> None:
        """Forget any workspace and warm start."""
        ...


def available_solvers() -> list[str]:
    """Names of the QP solvers installed (those qpsolvers finds), sorted."""
    import qpsolvers

    return sorted(qpsolvers.available_solvers)


def _check_name(name: str) -> None:
    installed = available_solvers()
    if name not in installed:
        known = (
            f" Install it with `pip install {SOLVER_EXTRAS[name]}`."
            if name in SOLVER_EXTRAS
            else ""
        )
        raise SolverNotFoundError(
            f"solver {name!r} is not installed; installed solvers: {installed}.{known}"
            f" Supported by qpik: {sorted(SOLVER_EXTRAS)}"
        )


class QpsolversSolver:
    """Any qpsolvers backend, called through ``qpsolvers.solve_problem`` (warm-started by x0)."""

    def __init__(self, name: str, options: dict[str, Any] | None = None) -> None:
        _check_name(name)
        self.name = name
        self.options = {**ACCURATE_OPTIONS.get(name, {}), **(options or {})}
        self._x0: np.ndarray | None = None

    def reset(self) -> None:
        self._x0 = None

    def solve(self, qp: QP) -> QPOutcome:
        import qpsolvers
        from qpsolvers.warnings import SparseConversionWarning

        g, h = qp.one_sided()
        problem = qpsolvers.Problem(qp.P, qp.c, g, h, None, None, qp.lb, qp.ub)
        x0 = self._x0 if self._x0 is not None and self._x0.shape == qp.c.shape else None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SparseConversionWarning)
            warnings.simplefilter("ignore", PendingDeprecationWarning)  # osqp's raise_error
            sol = qpsolvers.solve_problem(problem, solver=self.name, initvals=x0, **self.options)
        if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
            return QPOutcome(None, False, f"{self.name}: not found")
        self._x0 = sol.x
        return QPOutcome(np.asarray(sol.x, dtype=float), True)


class DaqpSolver:
    """Fast path: one ``daqp.Model`` updated in place; the active set carries over."""

    name = "daqp"

    def __init__(self, options: dict[str, Any] | None = None) -> None:
        import daqp

        self._daqp = daqp
        self.settings = {**ACCURATE_OPTIONS["daqp"], **(options or {})}
        self._model: Any = None
        self._shape: tuple[int, int] | None = None

    def reset(self) -> None:
        self._model = None
        self._shape = None

    def solve(self, qp: QP) -> QPOutcome:
        n, p = qp.n, qp.n_ineq
        if p:
            a = qp.G
            bu = np.concatenate([qp.ub, qp.h])  # type: ignore[list-item]
            bl = np.concatenate([qp.lb, np.maximum(qp.row_lower(), -1e30)])
        else:
            a = np.zeros((0, n))
            bu, bl = qp.ub, qp.lb
        if self._shape != (n, p):
            self._model = self._daqp.Model()
            setup_flag = self._model.setup(qp.P, qp.c, a, bu, bl)[0]
            if setup_flag < 0:  # e.g. infeasible or non-convex at setup: the model is unusable
                self.reset()
                return QPOutcome(None, False, f"daqp setup exitflag {setup_flag}")
            settings = self._model.settings
            settings.update(self.settings)
            self._model.settings = settings
            self._shape = (n, p)
        else:
            if p:
                self._model.update(H=qp.P, f=qp.c, A=a, bupper=bu, blower=bl)
            else:  # daqp's update rejects a (0, n) A
                self._model.update(H=qp.P, f=qp.c, bupper=bu, blower=bl)
        x, _fval, exitflag, _info = self._model.solve()
        if exitflag < 1 or not np.all(np.isfinite(x)):
            self.reset()
            return QPOutcome(None, False, f"daqp exitflag {exitflag}")
        return QPOutcome(np.array(x, dtype=float), True)


class ProxqpSolver:
    """Fast path: a persistent ``proxsuite.proxqp.dense.QP`` with box constraints, warm-started."""

    name = "proxqp"

    def __init__(self, options: dict[str, Any] | None = None) -> None:
        from proxsuite import proxqp

        self._proxqp = proxqp
        self.options = {**ACCURATE_OPTIONS["proxqp"], **(options or {})}
        self._qp: Any = None
        self._shape: tuple[int, int] | None = None

    def reset(self) -> None:
        self._qp = None
        self._shape = None

    def solve(self, qp: QP) -> QPOutcome:
        n, p = qp.n, qp.n_ineq
        c_mat = qp.G if p else None
        u_vec = qp.h if p else None
        l_vec = qp.row_lower() if p else None
        if self._shape != (n, p):
            solver = self._proxqp.dense.QP(n, 0, p, True)
            solver.settings.eps_abs = self.options.get("eps_abs", 1e-14)
            solver.settings.eps_rel = self.options.get("eps_rel", 0.0)
            solver.settings.verbose = False
            solver.settings.initial_guess = (
                self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            solver.init(qp.P, qp.c, None, None, c_mat, l_vec, u_vec, qp.lb, qp.ub)
            self._qp = solver
            self._shape = (n, p)
        else:
            self._qp.update(qp.P, qp.c, None, None, c_mat, l_vec, u_vec, qp.lb, qp.ub)
        self._qp.solve()
        status = self._qp.results.info.status
        x = np.array(self._qp.results.x, dtype=float)
        if status != self._proxqp.QPSolverOutput.PROXQP_SOLVED or not np.all(np.isfinite(x)):
            self.reset()
            return QPOutcome(None, False, f"proxqp status {status}")
        return QPOutcome(x, True)


class OsqpSolver:
    """Fast path: a set-up ``osqp.OSQP`` updated in place (``A = [I; G]``), warm-started."""

    name = "osqp"

    def __init__(self, options: dict[str, Any] | None = None) -> None:
        import osqp
        from scipy import sparse

        self._osqp = osqp
        self._sparse = sparse
        self.options = {**ACCURATE_OPTIONS["osqp"], **(options or {})}
        self._solver: Any = None
        self._shape: tuple[int, int] | None = None

    def reset(self) -> None:
        self._solver = None
        self._shape = None

    def solve(self, qp: QP) -> QPOutcome:
        sp = self._sparse
        n, p = qp.n, qp.n_ineq
        # A = [I; G] column by column: the diagonal entry of I, then the p entries of G
        ax = np.column_stack([np.ones(n), qp.G.T]).ravel() if p else np.ones(n)  # type: ignore[union-attr]
        lo = np.concatenate([qp.lb, qp.row_lower()]) if p else qp.lb
        hi = np.concatenate([qp.ub, qp.h]) if p else qp.ub  # type: ignore[list-item]
        if self._shape != (n, p):
            # Fixed patterns, so that updates never change the sparsity: P's full upper triangle,
            # and only the diagonal of I in A (with I's zeros stored explicitly, osqp ended about
            # half of the bound-active IK QPs of a random Panda state "solved inaccurate").
            p_mat = sp.csc_matrix(np.triu(np.ones((n, n))))
            rows = np.concatenate([[j, *range(n, n + p)] for j in range(n)])
            a_mat = sp.csc_matrix((ax, rows, np.arange(0, (1 + p) * n + 1, 1 + p)), (n + p, n))
            solver = self._osqp.OSQP()
            opts = dict(self.options)
            solver.setup(P=p_mat, q=qp.c, A=a_mat, l=lo, u=hi, **opts)
            self._solver = solver
            self._shape = (n, p)
        # CSC stores column-major: take the upper triangle column by column
        px = _triu_csc_values(qp.P)
        self._solver.update(Px=px, q=qp.c, Ax=ax, l=lo, u=hi)
        res = self._solver.solve(raise_error=False)
        x = np.asarray(res.x, dtype=float)
        status = str(getattr(res.info, "status", "")).lower()
        if "solved" not in status or "inaccurate" in status or not np.all(np.isfinite(x)):
            self.reset()
            return QPOutcome(None, False, f"osqp status {status}")
        return QPOutcome(x, True)


def _triu_csc_values(mat: np.ndarray) -> np.ndarray:
    """Values of the upper triangle of ``mat`` in CSC order (column by column, rows 0..j)."""
    n = mat.shape[0]
    return np.concatenate([mat[: j + 1, j] for j in range(n)])


_FAST = {"daqp": DaqpSolver, "proxqp": ProxqpSolver, "osqp": OsqpSolver}


def make_solver(name: str, options: dict[str, Any] | None = None, *, fast: bool = True) -> QPSolver:
    """A solver by name; the fast path where qpik has one and ``fast`` is True.

    Raises
    ------
    SolverNotFoundError
        If ``name`` is unknown or not installed; the message lists the installed solvers and
        the pip extra to install.
    """
    if not isinstance(name, str):
        raise SolverNotFoundError(f"solver must be a string name, got {name!r}")
    _check_name(name)
    if fast and name in _FAST:
        return _FAST[name](options)  # type: ignore[no-any-return]
    return QpsolversSolver(name, options)
