"""QP solvers chosen by name.

Every solver that :mod:`qpsolvers` has installed works through ``qpsolvers.solve_problem``.
``daqp``, ``proxqp`` and ``osqp`` also have a *fast path* that keeps the solver's workspace
between steps and warm-starts it (a ``daqp.Model`` updated in place, a
``proxsuite.proxqp.dense.QP`` with ``update``, a set-up ``osqp.OSQP`` with ``update``).

The problem is always ``min ½ xᵀPx + cᵀx  s.t.  lb ≤ x ≤ ub,  h_lo ≤ G x ≤ h`` with box bounds
passed as box bounds. Every answer is *polished* (:func:`polish`): refined onto its active set
and checked against the KKT conditions, so that a polished point is the QP's exact solution to
rounding, lies exactly on its active bounds, and — with no bound active on qpik's weighted QP —
equals the closed form to rounding (1e-8 rad/s) for every solver (``docs/design.md`` §4). The
outcome says whether the polish succeeded (:class:`QPOutcome` ``polished``, ``active``,
multipliers).
User ``solver_options`` override qpik's accurate defaults and are validated, with a probe
solve, when the solver is made (:func:`make_solver`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..errors import SolverNotFoundError
from .backends import (
    POLISHED_ACCURACY,
    DaqpSolver,
    OsqpSolver,
    ProxqpSolver,
    QpsolversSolver,
    finish,
    fixed_variables,
    triu_csc_values,
)
from .options import ACCURATE_OPTIONS, check_options
from .problem import QP, ActiveSet, QPOutcome, QPSolver
from .refine import Polished, polish

__all__ = [
    "ACCURATE_OPTIONS",
    "POLISHED_ACCURACY",
    "QP",
    "SOLVER_EXTRAS",
    "ActiveSet",
    "DaqpSolver",
    "OsqpSolver",
    "Polished",
    "ProxqpSolver",
    "QPOutcome",
    "QPSolver",
    "QpsolversSolver",
    "available_solvers",
    "finish",
    "fixed_variables",
    "make_solver",
    "polish",
]

_triu_csc_values = triu_csc_values

#: pip extra that installs each solver qpik knows about.
SOLVER_EXTRAS = {
    "daqp": "qpik (core dependency)",
    "osqp": "qpik (core dependency)",
    "proxqp": "qpik (core dependency)",
    "quadprog": "qpik[quadprog]",
    "clarabel": "qpik[clarabel]",
    "piqp": "qpik[piqp]",
}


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


#: the solvers with a persistent, warm-started workspace, built from their options
_FAST: dict[str, Callable[[dict[str, Any]], QPSolver]] = {
    "daqp": DaqpSolver,
    "proxqp": ProxqpSolver,
    "osqp": OsqpSolver,
}


def make_solver(name: str, options: dict[str, Any] | None = None, *, fast: bool = True) -> QPSolver:
    """A solver by name; the fast path where qpik has one and ``fast`` is True.

    ``options`` are checked against the solver before it is returned: each name must be one of
    the solver's settings, each value of the setting's type, and a probe solve of a small QP
    with all of them must succeed (:func:`qpik.solvers.options.check_options`).

    Raises
    ------
    SolverNotFoundError
        If ``name`` is unknown or not installed; the message lists the installed solvers and
        the pip extra to install.
    ConfigError
        If an option is unknown, of the wrong type, or makes the solver fail; the one-line
        message names the option, its value and why.
    """
    if not isinstance(name, str):
        raise SolverNotFoundError(f"solver must be a string name, got {name!r}")
    _check_name(name)
    use_fast = fast and name in _FAST

    def build(opts: dict[str, Any]) -> QPSolver:
        if use_fast:
            return _FAST[name](opts)
        return QpsolversSolver(name, opts)

    return build(check_options(name, options, use_fast, build))
