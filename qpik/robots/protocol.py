r"""What a robot gives the controllers and tasks: the :class:`Robot` protocol.

Implemented by :class:`~qpik.robots.DHChain`, :class:`~qpik.robots.tree.TreeChain` (and its URDF
form :class:`~qpik.robots.urdf.UrdfRobot`) and :class:`qpik.robots.mujoco.MujocoRobot`.

Conventions
-----------
* ``q`` has shape ``(n,)``: angles [rad] (lengths [m] for a prismatic joint).
* ``pose(q)`` is the world pose of the tip, a ``(4, 4)`` homogeneous transform
  :math:`\begin{bmatrix} R & p \\ 0 & 1 \end{bmatrix}`.
* ``pose_jacobian(q)`` is the ``(6, n)`` world-frame Jacobian at the tip point, linear rows
  first: :math:`[\dot p; \omega] = [J_v; J_\omega]\,\dot q`, with :math:`\dot p` the velocity
  of the tip's origin and :math:`\omega` the angular velocity of its frame, both in world
  axes (pinocchio's ``LOCAL_WORLD_ALIGNED``).
* ``position(q) = pose(q)[:3, 3]`` and ``jacobian(q) = pose_jacobian(q)[:3]`` [m/rad].
* ``hessian(q)`` has shape ``(n, 3, n)``: ``H[i] = ∂J/∂q_i`` of the position Jacobian.
* ``manipulability(q)`` is :math:`w = \sqrt{\det(J J^T)}` of the position rows [m³] and
  ``manipulability_gradient(q)`` its analytic gradient ``(n,)``.
* ``kinematics(q)`` returns ``(x, J, w, ∇w)`` from one forward pass.
* Every method validates ``q`` (``check_q``) and raises
  :class:`~qpik.errors.InvalidInputError` for a wrong shape or a non-finite entry.

Optional
--------
``tip_kinematics(q) -> TipKinematics`` (:mod:`qpik.robots.tip`): the pose, the pose Jacobian,
``w`` and ``∇w`` from one forward pass, shared by every task of a step. The DH and URDF chains
have it (compiled, cached on the values of ``q``); a robot without it (not part of
:class:`Robot`) gets the same rows from its individual methods.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .limits import JointLimits


@runtime_checkable
class Robot(Protocol):
    """A serial robot's kinematics and joint limits (module docstring for the conventions)."""

    name: str
    limits: JointLimits

    @property
    def n(self) -> int:
        """Number of joints."""
        ...

    def check_q(self, q: object, name: str = "q") -> np.ndarray:
        """``q`` as a finite float array of shape ``(n,)``, or ``InvalidInputError``."""
        ...

    def with_limits(self, limits: JointLimits) -> Robot:
        """A copy with other joint limits."""
        ...

    def pose(self, q: object) -> np.ndarray:
        """World pose of the tip (4, 4)."""
        ...

    def pose_jacobian(self, q: object) -> np.ndarray:
        """World Jacobian ``[J_v; J_ω]`` (6, n) at the tip point."""
        ...

    def position(self, q: object) -> np.ndarray:
        """Tip position (3,) [m]."""
        ...

    def jacobian(self, q: object) -> np.ndarray:
        """Position Jacobian (3, n) [m/rad]."""
        ...

    def position_and_jacobian(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """``(position(q), jacobian(q))`` from one forward pass."""
        ...

    def hessian(self, q: object) -> np.ndarray:
        """Positional kinematic Hessian (n, 3, n), ``H[i] = ∂J/∂q_i`` [m/rad²]."""
        ...

    def manipulability(self, q: object) -> float:
        """``w = sqrt(det(J Jᵀ))`` [m³]."""
        ...

    def manipulability_gradient(self, q: object) -> np.ndarray:
        """``∇w`` (n,) [m³/rad]."""
        ...

    def kinematics(self, q: object) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """``(x, J, w, ∇w)`` from one forward pass."""
        ...
