"""Online motion: the bounded cold start and the handover as a per-cycle controller."""

from .online import ColdStart, CommandKind, MotionPhase, MotionStatus, MotionStep
from .pose import PoseHold, PoseReference, PoseSample, PoseTrajectory
from .pose_line import plan_pose_line
from .pose_motion import PoseColdStart, PoseMotionStep
from .reference import PathTiming, PlannedPath, PositionReference, plan_line_path

__all__ = [
    "ColdStart",
    "CommandKind",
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
    "plan_line_path",
    "plan_pose_line",
]
