r"""The constraint interface: rows ``h_lo ≤ G v ≤ h`` on the joint velocity of one step.

A limit is any object with a method ``compute(robot, q, dt) -> LimitRows``; :class:`Limit` is
the base class. The controller stacks the rows of every limit of a step under the joint box
(:class:`~qpik.limits.JointBoxLimit`, which the controller always applies, as box bounds).
Rows can make the QP infeasible where the box never is: the step then takes the fallback.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from .._validation import check_matrix, check_vector
from ..errors import InvalidInputError

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot


@dataclass(frozen=True)
class LimitRows:
    """Rows ``h_lo ≤ G v ≤ h`` [rad/s → row units]; ``h_lo`` None means ``−inf``.

    Attributes
    ----------
    G : (p, n) array
    h : (p,) array
    h_lo : (p,) array, optional
    """

    G: np.ndarray
    h: np.ndarray
    h_lo: np.ndarray | None = None


class Limit(ABC):
    """Base class of the row constraints."""

    @abstractmethod
    def compute(self, robot: Robot, q: np.ndarray, dt: float) -> LimitRows:
        """The rows at configuration ``q`` (n,) [rad] for a step of ``dt`` [s]."""


class LimitLike(Protocol):
    """What ``step(limits=[...])`` takes: a :class:`Limit`, or any object with ``compute``."""

    def compute(self, robot: Robot, q: np.ndarray, dt: float) -> LimitRows:
        """The rows at configuration ``q`` (n,) [rad] for a step of ``dt`` [s]."""
        ...


def check_limit_rows(label: str, rows: object, n: int) -> LimitRows:
    """Validate what a limit's ``compute`` returned: ``G`` (p, n), ``h`` (p,), ``h_lo ≤ h``.

    ``h`` may hold ``+inf`` (no upper side) and ``h_lo`` ``−inf``; NaN is rejected.
    """
    if not isinstance(rows, LimitRows):
        raise InvalidInputError(
            f"{label}.compute must return a qpik.limits.LimitRows, got {type(rows).__name__}"
        )
    g = check_matrix(f"{label}: G", rows.G, (None, n))
    h = check_vector(f"{label}: h", rows.h, g.shape[0], finite=False)
    if np.any(np.isnan(h)) or np.any(h == -np.inf):
        raise InvalidInputError(f"{label}: h must not be NaN or -inf, got {h}")
    lo = None
    if rows.h_lo is not None:
        lo = check_vector(f"{label}: h_lo", rows.h_lo, g.shape[0], finite=False)
        if np.any(np.isnan(lo)) or np.any(lo == np.inf) or np.any(lo > h):
            raise InvalidInputError(f"{label}: h_lo must satisfy -inf <= h_lo <= h, got {lo}")
    return LimitRows(g, h, lo)


def infeasibility(
    G: np.ndarray, h: np.ndarray, h_lo: np.ndarray | None, lo: np.ndarray, hi: np.ndarray
) -> str:
    """Why no ``v`` in the box ``[lo, hi]`` meets ``h_lo ≤ G v ≤ h`` (``""``: some ``v`` does).

    A row the box alone rules out is named (its least and largest ``G_i v`` over the box are
    ``Σ_j min/max(G_ij lo_j, G_ij hi_j)``); otherwise the rows together are checked by a
    feasibility linear program (:func:`scipy.optimize.linprog`, HiGHS). Called when a solver
    reports a step infeasible, to say so in the step's message.
    """
    low_end = np.minimum(G * lo, G * hi).sum(axis=1)  # min over the box of each G_i v
    high_end = np.maximum(G * lo, G * hi).sum(axis=1)
    tol = 1e-9 * np.maximum(1.0, np.abs(h))
    for i in np.flatnonzero(low_end > h + tol):
        return (
            f"the user rows are infeasible with the box: row {int(i)} needs G[{int(i)}] v <= "
            f"{h[i]:.6g}, but its least value in the joint box is {low_end[i]:.6g}"
        )
    lows = np.full(h.shape, -np.inf) if h_lo is None else h_lo
    for i in np.flatnonzero(high_end < lows - 1e-9 * np.maximum(1.0, np.abs(lows))):
        return (
            f"the user rows are infeasible with the box: row {int(i)} needs G[{int(i)}] v >= "
            f"{lows[i]:.6g}, but its largest value in the joint box is {high_end[i]:.6g}"
        )
    from scipy.optimize import linprog  # only on a failed step

    upper = np.isfinite(h)
    lower = np.isfinite(lows)
    a_ub = np.vstack([G[upper], -G[lower]])
    b_ub = np.concatenate([h[upper], -lows[lower]])
    res = linprog(
        np.zeros(G.shape[1]), A_ub=a_ub, b_ub=b_ub, bounds=list(zip(lo, hi, strict=True)),
        method="highs",
    )  # fmt: skip
    if res.status == 2:
        return (
            f"the user rows are infeasible with the box: no joint velocity in the box meets all "
            f"{G.shape[0]} rows together (each alone can be met)"
        )
    return ""
