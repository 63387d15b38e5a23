"""Robot models: DH chains, joint limits, built-in arms and MJCF export."""

from .chain import CONVENTIONS, DHChain, DHRow, manipulability_gradient_from
from .library import BUILTIN, from_table, panda, paper_arm, ur5
from .limits import JointLimits

__all__ = [
    "BUILTIN",
    "CONVENTIONS",
    "DHChain",
    "DHRow",
    "JointLimits",
    "from_table",
    "manipulability_gradient_from",
    "panda",
    "paper_arm",
    "ur5",
]
