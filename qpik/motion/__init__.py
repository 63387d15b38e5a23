"""Online motion: the bounded cold start and the handover as a per-cycle controller."""

from .config import ColdStartConfig
from .online import DEFAULT_PLANNER, ColdStart
from .planner import LineTiming, time_optimal_line
from .pose import PoseHold, PoseReference, PoseSample, PoseTrajectory
from .pose_line import plan_pose_line
from .pose_motion import PoseColdStart, PoseMotionStep
from .reference import PathTiming, PlannedPath, PositionReference
from .step import CommandKind, MotionPhase, MotionStatus, MotionStep

__all__ = [
    "DEFAULT_PLANNER",
    "ColdStart",
    "ColdStartConfig",
    "CommandKind",
    "LineTiming",
    "MotionPhase",
    "MotionStatus",
    "MotionStep",
    "PathTiming",
    "PlannedPath",
    "PoseColdStart",
    "PoseHold",
    "PoseMotionStep",
    "PoseReference",
    "PoseSample",
    "PoseTrajectory",
    "PositionReference",
    "plan_pose_line",
    "time_optimal_line",
]
