r"""Orientation task: the tool's world-frame rotation toward a target rotation.

.. math::

    e = \mathrm{rotvec}(R^* R^T), \qquad J = J_\omega, \qquad u = \omega^* + K e ,

``J_ω`` the angular rows of the world-frame pose Jacobian (``pose_jacobian(q)[3:]``), ``ω*``
an optional feed-forward angular velocity [rad/s]. For small errors ``ė ≈ ω* − J_ω v``, so the
error decays as ``e^{−K t}`` when the task is met.

Near π
------
``rotvec`` (:mod:`scipy.spatial.transform`) returns the *shorter* rotation, angle in
``[0, π]``. At an error of exactly π both axes ``±a`` are equally short and scipy picks one;
across π the error vector flips sign (its norm stays continuous). In a regulation loop the first
step already moves the error below π, so the flip happens at most once and only from that
measure-zero start.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from .._validation import short_repr
from ..errors import InvalidInputError
from .base import Task, TaskRows, check_gain, check_optional_vector, check_weight

#: largest ``‖RᵀR − I‖`` (and ``|det R − 1|``) accepted for a target rotation [1]
ROTATION_TOL = 1e-6


def check_rotation(name: str, target: object) -> np.ndarray:
    """A rotation matrix (3, 3) from a matrix or a ``scipy`` ``Rotation``; re-orthonormalised.

    Raises :class:`~qpik.errors.InvalidInputError` for a non-finite matrix, a wrong shape, or
    one farther than :data:`ROTATION_TOL` from a proper rotation (a reflection, a scaling).
    """
    if isinstance(target, Rotation):
        if not target.single:
            raise InvalidInputError(f"{name} must be a single rotation, got {len(target)}")
        return target.as_matrix()
    try:
        r = np.asarray(target, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name} must be a (3, 3) rotation, got {short_repr(target)}"
        ) from exc
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise InvalidInputError(f"{name} must be a finite (3, 3) rotation, got {short_repr(r)}")
    off = float(np.abs(r.T @ r - np.eye(3)).max())
    det = float(np.linalg.det(r))
    if off > ROTATION_TOL or abs(det - 1.0) > ROTATION_TOL:
        raise InvalidInputError(
            f"{name} must be a rotation (RᵀR = I within {ROTATION_TOL}, det +1), got "
            f"max|RᵀR − I| = {off:.3g}, det = {det:.6g}:\n{r}"
        )
    return Rotation.from_matrix(r).as_matrix()


def rotation_error(target: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """``rotvec(R* Rᵀ)`` (3,) [rad], world frame, the shorter rotation (module doc)."""
    return Rotation.from_matrix(target @ rotation.T).as_rotvec()


@dataclass(frozen=True, eq=False)
class OrientationTask(Task):
    """Drive the tip's world rotation to ``target`` (module doc).

    Parameters
    ----------
    target : (3, 3) array or scipy Rotation
        Target rotation ``R*`` of the tip in the world frame.
    gain : float
        ``K`` [1/s].
    weight : float, (3,) or (3, 3)
        ``W`` [1/(rad/s)²] (relative to the other tasks of the level).
    feedforward : (3,) array, optional
        ``ω*`` [rad/s], world frame.
    scalable : (3,) array, optional
        Feed-forward [rad/s] scaled by the step's ``s`` (first level only).
    """

    target: Any
    gain: float = 1.0
    weight: Any = 1.0
    feedforward: Any = None
    scalable: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "target", check_rotation("OrientationTask.target", self.target))
        object.__setattr__(self, "gain", check_gain("OrientationTask.gain", self.gain))
        object.__setattr__(self, "weight", check_weight("OrientationTask.weight", self.weight, 3))
        for name in ("feedforward", "scalable"):
            value = check_optional_vector(f"OrientationTask.{name}", getattr(self, name), 3)
            object.__setattr__(self, name, value)

    def error(self, robot: Any, q: np.ndarray) -> np.ndarray:
        """``rotvec(R* R(q)ᵀ)`` (3,) [rad]."""
        return rotation_error(self.target, robot.pose(q)[:3, :3])

    def compute(self, robot: Any, q: np.ndarray) -> TaskRows:
        """``J = J_ω`` (3, n), ``u = ω* + K e``."""
        pose = robot.pose(q)
        u = self.gain * rotation_error(self.target, pose[:3, :3])
        if self.feedforward is not None:
            u = u + self.feedforward
        jac = robot.pose_jacobian(q)[3:]
        return TaskRows(jac, u, self.weight, self.scalable)
