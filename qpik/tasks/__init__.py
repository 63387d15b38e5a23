"""Tasks: what a control step should achieve, one class per file (see :mod:`qpik.tasks.base`).

==============================  ======================================================
qpik                            mink / pink
==============================  ======================================================
:class:`PoseTask`               ``FrameTask``
:class:`PositionTask`           ``FrameTask`` with zero orientation cost
:class:`OrientationTask`        ``FrameTask`` with zero position cost
:class:`PostureTask`            ``PostureTask``
:class:`DampingTask`            ``DampingTask``
:class:`ManipulabilityTask`     (none: the null-space term of the closed form)
==============================  ======================================================
"""

from .base import Task, TaskRows
from .damping import DampingTask
from .manipulability import ManipulabilityTask
from .orientation import OrientationTask, rotation_error
from .pose import PoseTask, pose_error
from .position import PositionTask
from .posture import PostureTask

__all__ = [
    "DampingTask",
    "ManipulabilityTask",
    "OrientationTask",
    "PoseTask",
    "PositionTask",
    "PostureTask",
    "Task",
    "TaskRows",
    "pose_error",
    "rotation_error",
]
