"""The solvers: any qpsolvers backend, and the warm-started fast paths of daqp, proxqp, osqp.

Every ``solve`` ends with :func:`~qpik.solvers.refine.polish` on the solver's point and
multipliers: a polished outcome is the QP's exact KKT point (module doc there); when the
polish fails the solver's own point is returned with ``polished=False``.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Any

import numpy as np

from .options import ACCURATE_OPTIONS
from .problem import QP, QPOutcome
from .refine import polish

#: ``|x − x*|`` bound of a polished answer [units of x]: the KKT solve's rounding on qpik's
#: scaled QPs (curvature down to ~1e-9 at λ = 1e-4 m), checked against the closed form
POLISHED_ACCURACY = 1e-8


def finish(
    qp: QP, x: Any, y_box: Any = None, y_rows: Any = None, *, cross_check: bool = True
) -> QPOutcome:
    """The outcome of a solver that reports success with point ``x`` (and multipliers).

    A non-finite or mis-shaped ``x`` is a failure; otherwise ``x`` is polished (module doc).
    When the polish cannot certify ``x`` (for example an interior-point answer on an
    ill-conditioned QP, stopped inside a bound that is active at the optimum), the same QP is
    solved by daqp, an exact active-set method, and its polished answer is used, the message
    saying so (``cross_check``: daqp's own answers are not checked against daqp). Only when
    that fails too is the uncertified ``x`` returned (``polished=False``).
    """
    x = None if x is None else np.asarray(x, dtype=float)
    if x is None or x.shape != (qp.n,) or not np.all(np.isfinite(x)):
        return QPOutcome(None, False, "non-finite or mis-shaped point")
    yb = _vector(y_box, qp.n)
    yr = _vector(y_rows, qp.n_ineq)
    pol = polish(qp, x, y_box=yb, y_rows=yr)
    if not pol.success:
        exact = exact_answer(qp) if cross_check else None
        if exact is not None:
            why = f"not polished ({pol.message}); the QP's exact answer from daqp used"
            return replace(exact, message=why)
        return QPOutcome(x, True, f"not polished: {pol.message}")
    return QPOutcome(pol.x, True, "", True, pol.active, pol.y_box, pol.y_rows)


def exact_answer(qp: QP) -> QPOutcome | None:
    """daqp's polished answer of ``qp`` (an exact active-set method), or ``None`` if it has
    none: what :func:`finish` (and the compiled osqp and proxqp adapters) put in place of a
    point the polish cannot certify."""
    exact = DaqpSolver().solve(qp)
    return exact if exact.found and exact.polished else None


def rescue(qp: QP, x: Any, y_box: Any, y_rows: Any, why: str) -> QPOutcome:
    """The outcome of a solver that reports failure (``why``) with a point ``x``: its polished
    point if the polish certifies it as the KKT point (a convex QP's optimum, whatever the
    solver's status; ``message`` says so), else a failure."""
    x = None if x is None else np.asarray(x, dtype=float)
    if x is not None and x.shape == (qp.n,) and np.all(np.isfinite(x)):
        pol = polish(qp, x, y_box=_vector(y_box, qp.n), y_rows=_vector(y_rows, qp.n_ineq))
        if pol.success:
            note = f"{why}; its point polished to the KKT point"
            return QPOutcome(pol.x, True, note, True, pol.active, pol.y_box, pol.y_rows)
    return QPOutcome(None, False, why)


def _vector(y: Any, size: int) -> np.ndarray | None:
    if y is None:
        return None
    y = np.asarray(y, dtype=float).ravel()
    return y if y.shape == (size,) and np.all(np.isfinite(y)) else None


def fixed_variables(qp: QP) -> tuple[QP, np.ndarray] | None:
    r"""The QP without its fixed variables (``lb_i = ub_i``), or None when there are none.

    With ``f`` the free and ``b`` the fixed variables (``x_b = lb_b``):
    :math:`\min \tfrac12 x_f^T P_{ff} x_f + (c_f + P_{fb} x_b)^T x_f` under
    ``lb_f ≤ x_f ≤ ub_f`` and ``h_lo − G_b x_b ≤ G_f x_f ≤ h − G_b x_b``. Returns the reduced
    QP and the ``(n,)`` bool mask of the free variables.
    """
    fixed = qp.lb == qp.ub
    if not fixed.any():
        return None
    free = ~fixed
    xb = qp.lb[fixed]
    c = qp.c[free] + qp.P[np.ix_(free, fixed)] @ xb
    G = h = h_lo = None
    if qp.G is not None and qp.h is not None:
        shift = qp.G[:, fixed] @ xb
        G, h = qp.G[:, free], qp.h - shift
        h_lo = None if qp.h_lo is None else qp.h_lo - shift
    reduced = QP(qp.P[np.ix_(free, free)], c, qp.lb[free], qp.ub[free], G, h, h_lo)
    return reduced, free


class QpsolversSolver:
    """Any qpsolvers backend, called through ``qpsolvers.solve_problem`` (warm-started by x0).

    Fixed variables (``lb_i = ub_i``) are eliminated before the call and put back after
    (:func:`fixed_variables`): quadprog, for one, rejects the two opposite bounds of such a
    variable as linearly dependent constraints.
    """

    accuracy = POLISHED_ACCURACY

    def __init__(self, name: str, options: dict[str, Any] | None = None) -> None:
        self.name = name
        self.options = {**ACCURATE_OPTIONS.get(name, {}), **(options or {})}
        self._x0: np.ndarray | None = None

    def reset(self) -> None:
        self._x0 = None

    def solve(self, qp: QP) -> QPOutcome:
        reduced = fixed_variables(qp)
        if reduced is None:
            return self._solve_full(qp)
        sub, free = reduced
        x = qp.lb.copy()
        if sub.n:
            out = self._call(sub)
            if not out.found or out.x is None:
                return out
            x[free] = out.x
        return finish(qp, x)

    def _solve_full(self, qp: QP) -> QPOutcome:
        out = self._call(qp)
        if not out.found or out.polished:
            return out
        return finish(qp, out.x, out.y_box, out.y_rows)

    def _call(self, qp: QP) -> QPOutcome:
        """The backend's raw answer (x and multipliers), not polished."""
        import qpsolvers
        from qpsolvers.warnings import SparseConversionWarning

        g, h = qp.one_sided()
        problem = qpsolvers.Problem(qp.P, qp.c, g, h, None, None, qp.lb, qp.ub)
        x0 = self._x0 if self._x0 is not None and self._x0.shape == qp.c.shape else None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SparseConversionWarning)
            warnings.simplefilter("ignore", PendingDeprecationWarning)  # osqp's raise_error
            warnings.simplefilter("ignore", UserWarning)  # "OSQP exited with status ..."
            sol = qpsolvers.solve_problem(problem, solver=self.name, initvals=x0, **self.options)
        y_rows = None
        p = qp.n_ineq
        z = None if sol.z is None else np.asarray(sol.z, dtype=float).ravel()
        if z is not None and p:
            y_rows = z[:p] - z[p : 2 * p] if qp.h_lo is not None and z.size == 2 * p else z
        if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
            out = rescue(qp, sol.x, sol.z_box, y_rows, f"{self.name}: not found")
            return QPOutcome(None, False, out.message) if not out.found else out
        self._x0 = np.asarray(sol.x, dtype=float)
        return QPOutcome(self._x0, True, "", y_box=sol.z_box, y_rows=y_rows)


class DaqpSolver:
    """Fast path: one ``daqp.Model`` updated in place; the active set carries over."""

    name = "daqp"
    accuracy = POLISHED_ACCURACY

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
            g = qp.G
            a = g if g is None or g.flags.writeable else g.copy()  # daqp needs writeable arrays
            bu = np.concatenate([qp.ub, qp.h])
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
        x, _fval, exitflag, info = self._model.solve()
        if exitflag < 1 or not np.all(np.isfinite(x)):
            self.reset()
            return QPOutcome(None, False, f"daqp exitflag {exitflag}")
        lam = np.asarray(info.get("lam", ()), dtype=float) if isinstance(info, dict) else ()
        if len(lam) == n + p:
            return finish(qp, x, lam[:n], lam[n:], cross_check=False)
        return finish(qp, x, cross_check=False)


class ProxqpSolver:
    """Fast path: a persistent ``proxsuite.proxqp.dense.QP`` with box constraints, warm-started.

    Options are attributes of ``proxqp.dense.QP.settings`` (``eps_abs``, ``max_iter``, ...).

    Determinism: proxqp's own iterates are not bitwise reproducible — its vectorised (AVX2 /
    AVX-512) kernels round differently with the memory alignment of its buffers, so two fresh
    solvers on one QP can differ in the last bits, and no setting (threads, preconditioner,
    initial guess) removes that. The polished answer depends only on the QP and its active set,
    so it is bitwise reproducible, in one process and across processes, whenever the polish
    succeeds. A solve that proxqp fails and the polish cannot rescue (some strict-priority
    stage-2 QPs) leaves the controller to its fallback, and whether that happens can vary from
    run to run: strict priority with proxqp is outside the bitwise claims.
    """

    name = "proxqp"
    accuracy = POLISHED_ACCURACY

    def __init__(self, options: dict[str, Any] | None = None) -> None:
        from proxsuite import proxqp

        self._proxqp = proxqp
        self.options = {**ACCURATE_OPTIONS["proxqp"], **(options or {})}
        self._qp: Any = None
        self._shape: tuple[int, int] | None = None

    def reset(self) -> None:
        self._qp = None
        self._shape = None

    def configure(self, settings: Any) -> None:
        """Write qpik's settings and the user's options onto a ``proxqp`` ``Settings``."""
        settings.verbose = False
        settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        for key, value in self.options.items():
            setattr(settings, key, value)

    def solve(self, qp: QP) -> QPOutcome:
        n, p = qp.n, qp.n_ineq
        c_mat = qp.G if p else None
        u_vec = qp.h if p else None
        l_vec = qp.row_lower() if p else None
        if self._shape != (n, p):
            solver = self._proxqp.dense.QP(n, 0, p, True)
            self.configure(solver.settings)
            solver.init(qp.P, qp.c, None, None, c_mat, l_vec, u_vec, qp.lb, qp.ub)
            self._qp = solver
            self._shape = (n, p)
        else:
            self._qp.update(
                qp.P, qp.c, None, None, c_mat, l_vec, u_vec, qp.lb, qp.ub,
                **fresh_proximal(self._qp.settings),
            )  # fmt: skip
        self._qp.solve()
        results = self._qp.results
        status = results.info.status
        x = np.array(results.x, dtype=float)
        z = np.asarray(results.z, dtype=float)  # [rows, box]
        y_box = z[p : p + n] if z.size == p + n else None
        if status != self._proxqp.QPSolverOutput.PROXQP_SOLVED or not np.all(np.isfinite(x)):
            self.reset()
            return rescue(qp, x, y_box, z[:p], f"proxqp status {status}")
        return finish(qp, x, y_box, z[:p])


def fresh_proximal(settings: Any) -> dict[str, float]:
    """proxqp's proximal parameters ``ρ``, ``μ_eq``, ``μ_in`` at their defaults, for an
    ``update`` before a warm-started solve. Left out, proxqp carries the last solve's values
    over, and after a hard step they can stay small for thousands of iterations a solve (a run
    of ~500 consecutive steps at ~6 ms each among 10,000 closed-loop states of the paper arm,
    instead of ~30 µs); the warm start from the previous point is kept."""
    return {
        "rho": settings.default_rho,
        "mu_eq": settings.default_mu_eq,
        "mu_in": settings.default_mu_in,
    }


class OsqpSolver:
    """Fast path: a set-up ``osqp.OSQP`` updated in place (``A = [I; G]``), warm-started."""

    name = "osqp"
    accuracy = POLISHED_ACCURACY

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
        G = qp.G if p else None  # p > 0: G holds the p rows
        ax = np.column_stack([np.ones(n), G.T]).ravel() if G is not None else np.ones(n)
        lo = np.concatenate([qp.lb, qp.row_lower()]) if p else qp.lb
        hi = np.concatenate([qp.ub, qp.h]) if p else qp.ub
        if self._shape != (n, p):
            # Fixed patterns, so that updates never change the sparsity: P's full upper triangle,
            # and only the diagonal of I in A (with I's zeros stored explicitly, osqp ended about
            # half of the bound-active IK QPs of a random Panda state "solved inaccurate").
            p_mat = sp.csc_matrix(np.triu(np.ones((n, n))))
            rows = np.concatenate([[j, *range(n, n + p)] for j in range(n)])
            a_mat = sp.csc_matrix((ax, rows, np.arange(0, (1 + p) * n + 1, 1 + p)), (n + p, n))
            solver = self._osqp.OSQP()
            solver.setup(P=p_mat, q=qp.c, A=a_mat, l=lo, u=hi, **self.options)
            self._solver = solver
            self._shape = (n, p)
        # CSC stores column-major: take the upper triangle column by column
        px = triu_csc_values(qp.P)
        self._solver.update(Px=px, q=qp.c, Ax=ax, l=lo, u=hi)
        res = self._solver.solve(raise_error=False)
        x = np.asarray(res.x, dtype=float)
        status = str(getattr(res.info, "status", "")).lower()
        y = np.asarray(res.y, dtype=float) if res.y is not None else np.zeros(0)
        y_box, y_rows = (y[:n], y[n:]) if y.size == n + p else (None, None)
        if "solved" not in status or "inaccurate" in status or not np.all(np.isfinite(x)):
            self.reset()
            return rescue(qp, x, y_box, y_rows, f"osqp status {status}")
        return finish(qp, x, y_box, y_rows)


def triu_csc_values(mat: np.ndarray) -> np.ndarray:
    """Values of the upper triangle of ``mat`` in CSC order (column by column, rows 0..j)."""
    n = mat.shape[0]
    return np.concatenate([mat[: j + 1, j] for j in range(n)])
