r"""Linear rows on the joint velocity: ``G v ≤ h``.

Fixed rows, e.g. a corridor around a line: with a unit normal ``n̂`` and the tip's Jacobian,
``n̂ᵀ J v ≤ (d − n̂ᵀ p)/dt`` keeps the tip on one side of a plane after the step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import check_matrix, check_vector
from ..errors import InvalidInputError
from .base import Limit, LimitRows

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot


@dataclass(frozen=True, eq=False)
class LinearLimit(Limit):
    """``G v ≤ h``.

    Parameters
    ----------
    G : (p, n) array
        Rows [row unit per rad/s].
    h : (p,) array
        Right-hand side [row unit].
    """

    G: Any
    h: Any

    def __post_init__(self) -> None:
        g = check_matrix("LinearLimit.G", self.G, (None, None))
        object.__setattr__(self, "G", g)
        object.__setattr__(self, "h", check_vector("LinearLimit.h", self.h, g.shape[0]))

    def compute(self, robot: Robot, q: np.ndarray, dt: float) -> LimitRows:
        """The fixed rows (their width must be the robot's ``n``)."""
        if self.G.shape[1] != q.shape[0]:
            raise InvalidInputError(
                f"LinearLimit.G must have {q.shape[0]} columns for this robot, got {self.G.shape}"
            )
        return LimitRows(self.G, self.h)
