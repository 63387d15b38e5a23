r"""The joint box: position (exact sampled braking), velocity, acceleration and optional jerk
bounds on the next command, never empty (:func:`qpik.bounds.joint_box` has the formulas and
their precedence).

It is not a row limit: the controller always applies it, as the QP's box bounds, and its
fallback stays inside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import check_scalar
from ..bounds import JointBox, joint_box
from ..errors import InvalidInputError
from ..robots.limits import JointLimits


@dataclass(frozen=True, eq=False)
class JointBoxLimit:
    """The never-empty joint-velocity box of each step.

    Parameters
    ----------
    limits : JointLimits
        Position [rad], velocity [rad/s], acceleration [rad/s²], jerk [rad/s³] limits.
    dt : float
        Control period [s].
    use_jerk : bool or None
        Apply ``limits.j_max`` (ignored when the limits have none); None: when the step gets
        ``a_prev`` (:func:`qpik.bounds.jerk_bound_on`).
    """

    limits: JointLimits
    dt: float
    use_jerk: bool | None = False

    def __post_init__(self) -> None:
        if not isinstance(self.limits, JointLimits):
            raise InvalidInputError(
                f"JointBoxLimit.limits must be a JointLimits, got {type(self.limits).__name__}"
            )
        object.__setattr__(
            self, "dt", check_scalar("JointBoxLimit.dt", self.dt, low=0.0, low_open=True)
        )

    def box(self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None = None) -> JointBox:
        """The box for the step from ``q`` (n,) [rad] after the command ``v_prev`` (n,) [rad/s]
        (``a_prev`` (n,) [rad/s²] the previous acceleration, for the jerk bound)."""
        return joint_box(q, v_prev, self.dt, self.limits, a_prev, self.use_jerk)
