r"""Linear rows on the joint velocity: ``G v ≤ h``.

Fixed rows, e.g. a corridor around a line: with a unit normal ``n̂`` and the tip's Jacobian,
``n̂ᵀ J v ≤ (d − n̂ᵀ p)/dt`` keeps the tip on one side of a plane after the step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import check_matrix, check_vector, frozen_copy, overwrite
from ..errors import InvalidInputError
from .base import Limit, LimitRows

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot


@dataclass(frozen=True, eq=False)
class LinearLimit(Limit):
    """``G v ≤ h``.

    The limit keeps read-only copies of ``G`` and ``h`` (a caller's later change to its own
    arrays does not reach it, as with the tasks); :meth:`set` replaces them, checked as by the
    constructor, for rows that move every cycle.

    Parameters
    ----------
    G : (p, n) array
        Rows [row unit per rad/s], finite real numbers.
    h : (p,) array
        Right-hand side [row unit], finite real numbers.
    """

    G: Any
    h: Any

    def __post_init__(self) -> None:
        g, h = _checked(self.G, self.h)
        object.__setattr__(self, "G", frozen_copy(g))
        object.__setattr__(self, "h", frozen_copy(h))

    def set(self, G: object, h: object) -> None:
        """Replace the rows by ``G`` (p, n) and ``h`` (p,) (any ``p``; checked as by the
        constructor, before anything changes). Rows of the same shape as before are written
        into the limit's own arrays: no allocation."""
        g, hv = _checked(G, h)
        overwrite(self, "G", g)
        overwrite(self, "h", hv)

    def compute(self, robot: Robot, q: np.ndarray, dt: float) -> LimitRows:
        """The rows (their width must be the robot's ``n``): the limit's own arrays behind the
        read-only fields, handed to the solvers as they are (no copy; the controller does not
        write them)."""
        if self.G.shape[1] != q.shape[0]:
            raise InvalidInputError(
                f"LinearLimit.G must have {q.shape[0]} columns for this robot, got {self.G.shape}"
            )
        return LimitRows(_owned(self.G), _owned(self.h))


def _checked(G: object, h: object) -> tuple[np.ndarray, np.ndarray]:
    g = check_matrix("LinearLimit.G", G, (None, None))
    return g, check_vector("LinearLimit.h", h, g.shape[0])


def _owned(view: np.ndarray) -> np.ndarray:
    """The writeable array behind a field's read-only view (the view itself if there is none)."""
    base = view.base
    return base if base.__class__ is np.ndarray and base.shape == view.shape else view
