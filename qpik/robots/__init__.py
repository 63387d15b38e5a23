"""Robot models: the Robot protocol, DH chains, URDF chains, joint limits, built-in arms, MJCF."""

from .chain import CONVENTIONS, DHChain, DHRow, manipulability_gradient_from
from .library import BUILTIN, from_table, panda, paper_arm, ur5
from .limits import JointLimits
from .protocol import Robot
from .tip import TipKinematics
from .tree import TreeChain
from .urdf import (
    UrdfError,
    UrdfRobot,
    example_arm7,
    from_urdf,
    from_urdf_string,
    urdf_robot_from_table,
)

__all__ = [
    "BUILTIN",
    "CONVENTIONS",
    "DHChain",
    "DHRow",
    "JointLimits",
    "Robot",
    "TipKinematics",
    "TreeChain",
    "UrdfError",
    "UrdfRobot",
    "example_arm7",
    "from_table",
    "from_urdf",
    "from_urdf_string",
    "manipulability_gradient_from",
    "panda",
    "paper_arm",
    "ur5",
    "urdf_robot_from_table",
]
