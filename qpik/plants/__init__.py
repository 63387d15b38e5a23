"""Physics plants and MuJoCo robot models (``[plant] kind = "mujoco"``).

* :class:`MujocoPlant` — a MuJoCo-simulated arm under joint-velocity commands, with velocity or
  position servos; the same :class:`~qpik.plant.Plant` protocol as the kinematic plant.
* :class:`MujocoRobot` — the controller's kinematics (``J`` from ``mj_jacSite``, the analytic
  kinematic Hessian, ``∇w``) of a user's MJCF model.
* :func:`make_plant` — the plant a scenario's ``[plant]`` table asks for.
* :class:`RecordingPlant`, :func:`simulate_recorded` — a run that also keeps the plant's
  per-step samples (the measured ``qvel``; tests, figures).

``mujoco`` (the ``qpik[mujoco]`` extra) is imported only when one of these is built.
"""

from .factory import PLANTS, make_plant
from .model import MjcfSource, MujocoRobot, robot_from_table
from .mujoco import MujocoPlant, Servo
from .recording import RecordingPlant, simulate_recorded

__all__ = [
    "PLANTS",
    "MjcfSource",
    "MujocoPlant",
    "MujocoRobot",
    "RecordingPlant",
    "Servo",
    "make_plant",
    "robot_from_table",
    "simulate_recorded",
]
