"""Plants: what the commands drive (``[plant] kind = "kinematic"`` or ``"mujoco"``).

* :class:`KinematicPlant` (:mod:`qpik.sim.plant`) — the paper's first-order actuator lag.
* :class:`MujocoPlant` — a MuJoCo-simulated arm under joint-velocity commands, with velocity or
  position servos (:mod:`.servo`); the same :class:`~qpik.sim.plant.Plant` protocol as the
  kinematic plant; :mod:`.margins` bounds its measured motion.
* :func:`make_plant` — the plant a scenario's ``[plant]`` table asks for.
* :class:`RecordingPlant` — a wrapper that keeps the plant's per-step samples (the measured
  ``qvel``); :func:`qpik.sim.recorded.simulate_recorded` runs a scenario with it.

The MuJoCo robot models (:class:`~qpik.robots.mujoco.MujocoRobot`) live in :mod:`qpik.robots`.
``mujoco`` (the ``qpik[mujoco]`` extra) is imported only when one of these is built.
"""

from .factory import PLANTS, make_plant
from .mujoco import MujocoPlant
from .recording import RecordingPlant
from .servo import Servo

__all__ = [
    "PLANTS",
    "MujocoPlant",
    "RecordingPlant",
    "Servo",
    "make_plant",
]
