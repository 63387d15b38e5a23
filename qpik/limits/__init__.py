"""Limits: constraints on one step's joint velocity, one class per file.

:class:`JointBoxLimit` is the never-empty joint box every step obeys (box bounds; it lives
with the box's formulas, in :mod:`qpik.bounds`);
:class:`LinearLimit` and a user's own :class:`Limit` add rows ``G v ≤ h``;
:class:`CollisionLimit` adds collision-avoidance rows, relaxable (:mod:`qpik.limits.relax`).
"""

from ..bounds import JointBoxLimit
from .base import Limit, LimitRows
from .collision import CollisionLimit
from .linear import LinearLimit

__all__ = ["CollisionLimit", "JointBoxLimit", "Limit", "LimitRows", "LinearLimit"]
