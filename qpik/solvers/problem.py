"""The QP every solver receives, what it returns, and the solver interface."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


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
        return np.vstack([self.G, -self.G]), np.concatenate([self.h, -self.h_lo])

    def row_lower(self) -> np.ndarray:
        """Lower bounds of the rows (``-inf`` where one-sided)."""
        p = self.n_ineq
        return np.full(p, -np.inf) if self.h_lo is None else self.h_lo

    def rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(G, h_lo, h)`` with ``G`` of shape ``(p, n)`` (``(0, n)`` when there are no rows)."""
        if self.G is None or self.h is None:
            return np.zeros((0, self.n)), np.zeros(0), np.zeros(0)
        return self.G, self.row_lower(), self.h

    @property
    def n(self) -> int:
        """Number of decision variables."""
        return int(self.c.shape[0])

    @property
    def n_ineq(self) -> int:
        """Number of general inequality rows."""
        return 0 if self.G is None else int(self.G.shape[0])


@dataclass(frozen=True)
class ActiveSet:
    """Which constraints hold with equality at a point.

    Attributes
    ----------
    lower, upper : (n,) bool arrays
        ``x_i = lb_i`` / ``x_i = ub_i`` (both for a fixed variable, ``lb_i = ub_i``).
    rows_lower, rows_upper : (p,) bool arrays
        ``G_j x = h_lo_j`` / ``G_j x = h_j``.
    """

    lower: np.ndarray
    upper: np.ndarray
    rows_lower: np.ndarray
    rows_upper: np.ndarray

    @property
    def box(self) -> np.ndarray:
        """``(n,)`` bool: variables at a bound."""
        return self.lower | self.upper

    def any(self) -> bool:
        """Whether any bound or row is active."""
        return bool(self.box.any() or self.rows_lower.any() or self.rows_upper.any())


@dataclass(frozen=True)
class QPOutcome:
    """What a solver returned.

    Attributes
    ----------
    x : (n,) array or None
        The solution (None if nothing usable).
    found : bool
        Whether the solver reports success.
    message : str
        Why not, when ``found`` is False.
    polished : bool
        ``x`` was refined onto its active set and satisfies the KKT conditions to rounding
        (:func:`qpik.solvers.polish`): active bounds hold exactly (``x_i == lb_i``), so an
        active test at any tolerance below the box width is right. False: ``x`` is the solver's
        own point, accurate to its tolerances only.
    active : ActiveSet or None
        The active set certified by the polish (None when not polished).
    y_box : (n,) array or None
        Multipliers of the bounds, qpsolvers' sign convention: ``> 0`` at ``ub``, ``< 0`` at
        ``lb``; stationarity ``P x + c + Gᵀ y_rows + y_box = 0``.
    y_rows : (p,) array or None
        Multipliers of the rows (``> 0`` at ``h``, ``< 0`` at ``h_lo``).
    """

    x: np.ndarray | None
    found: bool
    message: str = ""
    polished: bool = False
    active: ActiveSet | None = None
    y_box: np.ndarray | None = None
    y_rows: np.ndarray | None = None


class QPSolver(Protocol):
    """A named solver that may keep state (workspace, warm start) between calls.

    ``accuracy`` [units of ``x``] bounds ``|x − x*|`` of a polished answer on qpik's scaled QPs
    (the strict-priority cascade sizes its slack ``δ`` from it).
    """

    name: str
    accuracy: float

    def solve(self, qp: QP) -> QPOutcome:
        """Solve ``qp``; never raises for numerical failure (returns ``found=False``)."""
        ...

    def reset(self) -> None:
        """Forget any workspace and warm start."""
        ...
