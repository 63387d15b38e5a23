r"""Environment obstacles: a shape at a world pose, static or moved every cycle by the user.

An :class:`Obstacle` has a twist ``(ṗ, ω)`` [m/s, rad/s] (the velocity of its frame's origin and
its angular velocity, world axes): given to :meth:`Obstacle.move`, or estimated there from the
last two poses, ``ṗ = (p_k − p_{k−1})/Δt`` and ``ω = log(R_k R_{k−1}ᵀ)/Δt``. A point ``x`` of
the obstacle moves at ``ṗ + ω × (x − p)``; the collision rows use it at the witness point
(:mod:`qpik.limits.collision`).
"""

from __future__ import annotations

import numpy as np

from .._validation import check_scalar, check_vector
from .shapes import GeometryError, Shape, check_pose


def _log_rotation(r: np.ndarray) -> np.ndarray:
    """The rotation vector (3,) [rad] of ``r`` (3, 3)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_rotvec()


def _frozen(arr: np.ndarray) -> np.ndarray:
    """A read-only copy of ``arr`` (never the caller's own array)."""
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out


class Obstacle:
    """A shape in the world (module doc).

    Parameters
    ----------
    shape : Sphere, Capsule, Cylinder, Box or Plane
    pose : (4, 4) array
        World pose of the shape's frame [m] (default identity).
    velocity : (3,) or (6,) array, optional
        Linear velocity [m/s] of the frame's origin, or the twist ``(ṗ, ω)``; default 0.
    name : str
        The name a pair of :class:`~qpik.limits.CollisionLimit` may use.

    ``pose`` and ``twist`` are read-only arrays, replaced (never changed in place) by
    :meth:`move`: a new array is a new state, which is how the collision kernels know when to
    re-read them.
    """

    def __init__(
        self,
        shape: Shape,
        pose: object = None,
        velocity: object = None,
        *,
        name: str = "obstacle",
    ) -> None:
        if not hasattr(shape, "kind"):
            raise GeometryError(
                f"obstacle {name!r}: unknown shape {type(shape).__name__}; valid: Sphere, "
                "Capsule, Cylinder, Box, Plane"
            )
        self.shape = shape
        self.name = str(name)
        self.pose = _frozen(np.eye(4) if pose is None else check_pose(f"obstacle {name!r}", pose))
        self.twist = _frozen(self._twist(velocity))

    def _twist(self, velocity: object) -> np.ndarray:
        if velocity is None:
            return np.zeros(6)
        arr = np.asarray(velocity, dtype=float)
        size = 6 if arr.shape == (6,) else 3
        v = check_vector(f"obstacle {self.name!r}: velocity", arr, size)
        return v if size == 6 else np.concatenate([v, np.zeros(3)])

    def __repr__(self) -> str:
        return f"Obstacle({self.shape!r}, name={self.name!r})"

    def move(self, pose: object, velocity: object = None, dt: float | None = None) -> None:
        """Put the obstacle at ``pose`` (4, 4) with ``velocity`` ((3,) or (6,) twist), or, if
        ``velocity`` is None and ``dt`` [s] is given, the twist from the last two poses; with
        neither, the obstacle is at rest."""
        new = check_pose(f"obstacle {self.name!r}", pose)
        if velocity is None and dt is not None:
            dt = check_scalar(f"obstacle {self.name!r}: dt", dt, low=0.0, low_open=True)
            lin = (new[:3, 3] - self.pose[:3, 3]) / dt
            ang = _log_rotation(new[:3, :3] @ self.pose[:3, :3].T) / dt
            twist = np.concatenate([lin, ang])
        else:
            twist = self._twist(velocity)
        self.pose, self.twist = _frozen(new), _frozen(twist)

    def point_velocity(self, point: np.ndarray) -> np.ndarray:
        """Velocity (3,) [m/s] of the obstacle's point ``point`` (3,) [m]."""
        return self.twist[:3] + np.cross(self.twist[3:], point - self.pose[:3, 3])
