"""Online motion: the bounded cold start and the handover as a per-cycle controller."""

from .online import ColdStart, CommandKind, MotionPhase, MotionStatus, MotionStep
from .reference import PathTiming, PlannedPath, PositionReference, plan_line_path

__all__ = [
    "ColdStart",
    "CommandKind",
    "MotionPhase",
    "MotionStatus",
    "MotionStep",
    "PathTiming",
    "PlannedPath",
    "PositionReference",
    "plan_line_path",
]
