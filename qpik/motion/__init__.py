"""Online motion: the bounded cold start and the handover as a per-cycle controller."""

from .online import DEFAULT_PLANNER, ColdStart
from .planner import LineTiming, time_optimal_line
from .reference import PathTiming, PlannedPath, PositionReference
from .step import CommandKind, MotionPhase, MotionStatus, MotionStep

__all__ = [
    "DEFAULT_PLANNER",
    "ColdStart",
    "CommandKind",
    "LineTiming",
    "MotionPhase",
    "MotionStatus",
    "MotionStep",
    "PathTiming",
    "PlannedPath",
    "PositionReference",
    "time_optimal_line",
]
