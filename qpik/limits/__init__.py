"""Limits: constraints on one step's joint velocity, one class per file.

:class:`JointBoxLimit` is the never-empty joint box every step obeys (box bounds);
:class:`LinearLimit` and a user's own :class:`Limit` add rows ``G v ≤ h``.
"""

from .base import Limit, LimitRows
from .joint_box import JointBoxLimit
from .linear import LinearLimit

__all__ = ["JointBoxLimit", "Limit", "LimitRows", "LinearLimit"]
