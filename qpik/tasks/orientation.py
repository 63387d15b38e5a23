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
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._optional import is_scipy_rotation
from .._validation import as_real_array, short_repr
from ..compiled.jit import jit
from ..compiled.rotation_kernels import quaternion_kernel, rotation_error_kernel
from ..compiled.task_rows import KIND_ORIENTATION
from ..errors import InvalidInputError
from ..robots.tip import is_compiled_pass, pose_and_jacobian, tip_pose
from .base import (
    CheckedRows,
    CompiledSpec,
    Driven,
    Task,
    TaskRows,
    check_gain,
    check_optional_vector,
    check_weight,
    constant,
    overwrite,
    weight_spec,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot

_F64 = np.dtype(np.float64)

#: largest ``‖RᵀR − I‖`` (and ``|det R − 1|``) accepted for a target rotation [1]
ROTATION_TOL = 1e-6
#: largest ``‖RᵀR − I‖`` re-orthonormalised through the quaternion alone (scipy's own test) [1]
ORTHONORMAL_TOL = 1e-12


def check_rotation(name: str, target: object) -> np.ndarray:
    """A rotation matrix (3, 3) from a matrix or a ``scipy`` ``Rotation``; re-orthonormalised.

    Raises :class:`~qpik.errors.InvalidInputError` for a non-finite matrix, a wrong shape, or
    one farther than :data:`ROTATION_TOL` from a proper rotation (a reflection, a scaling).
    """
    if is_scipy_rotation(target):
        if not target.single:
            raise InvalidInputError(f"{name} must be a single rotation, got {len(target)}")
        return target.as_matrix()
    r = as_real_array(name, target, "a (3, 3) rotation")
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise InvalidInputError(f"{name} must be a finite (3, 3) rotation, got {short_repr(r)}")
    off = float(np.abs(r.T @ r - np.eye(3)).max())
    det = float(np.linalg.det(r))
    if off > ROTATION_TOL or abs(det - 1.0) > ROTATION_TOL:
        raise InvalidInputError(
            f"{name} must be a rotation (RᵀR = I within {ROTATION_TOL}, det +1), got "
            f"max|RᵀR − I| = {off:.3g}, det = {det:.6g}:\n{r}"
        )
    if off > ORTHONORMAL_TOL:  # scipy projects it onto the rotations (SVD) first
        from scipy.spatial.transform import Rotation

        return Rotation.from_matrix(r).as_matrix()
    out = np.empty((3, 3))
    orthonormalize_kernel(np.ascontiguousarray(r), out)
    return out


def set_rotation(name: str, target: object, out: np.ndarray) -> None:
    """Write the rotation ``target`` (3, 3), checked as by :func:`check_rotation`, into the
    upper-left block of ``out`` (3, 3) or (4, 4): a C-contiguous float64 matrix within
    :data:`ORTHONORMAL_TOL` of a rotation in one kernel call, no allocation; any other input
    through :func:`check_rotation` (which raises, naming ``name``)."""
    t = target
    if not (t.__class__ is np.ndarray and t.dtype is _F64 and t.shape == (3, 3)
            and t.flags.c_contiguous and rotation_kernel(t, out)):  # fmt: skip
        out[:3, :3] = check_rotation(name, target)


@jit()
def rotation_kernel(r, out):
    """``out[:3, :3]`` = :func:`orthonormalize_kernel` of ``r[:3, :3]`` and ``True`` if that
    block is finite, within :data:`ORTHONORMAL_TOL` of orthonormal and of determinant within
    :data:`ROTATION_TOL` of 1; else ``False`` and ``out`` unchanged."""
    off = 0.0
    for i in range(3):
        for j in range(3):
            if not np.isfinite(r[i, j]):
                return False
            d = r[0, i] * r[0, j] + r[1, i] * r[1, j] + r[2, i] * r[2, j]
            off = max(off, abs(d - 1.0) if i == j else abs(d))
    det = (
        r[0, 0] * (r[1, 1] * r[2, 2] - r[1, 2] * r[2, 1])
        - r[0, 1] * (r[1, 0] * r[2, 2] - r[1, 2] * r[2, 0])
        + r[0, 2] * (r[1, 0] * r[2, 1] - r[1, 1] * r[2, 0])
    )
    if not (off <= ORTHONORMAL_TOL and abs(det - 1.0) <= ROTATION_TOL):
        return False
    orthonormalize_kernel(r, out)
    return True


@jit()
def orthonormalize_kernel(r, out):
    """``out`` (3, 3): the rotation of the unit quaternion of ``r`` (:func:`quaternion_kernel`),
    scipy's ``as_matrix`` formula: ``r`` re-orthonormalised to rounding."""
    x, y, z, w = quaternion_kernel(r)
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    out[0, 0], out[0, 1], out[0, 2] = x2 - y2 - z2 + w2, 2.0 * (xy - zw), 2.0 * (xz + yw)
    out[1, 0], out[1, 1], out[1, 2] = 2.0 * (xy + zw), -x2 + y2 - z2 + w2, 2.0 * (yz - xw)
    out[2, 0], out[2, 1], out[2, 2] = 2.0 * (xz - yw), 2.0 * (yz + xw), -x2 - y2 + z2 + w2


def rotation_error(target: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """``rotvec(R* Rᵀ)`` (3,) [rad] of ``rotation`` (3, 3) against ``target`` (3, 3), world
    frame, the shorter rotation (module doc, :func:`rotation_error_kernel`)."""
    out = np.empty(3)
    target = as_matrix("target", target, (3, 3))
    rotation_error_kernel(target, as_matrix("rotation", rotation, (3, 3)), out, 0)
    return out


def as_matrix(name: str, r: object, shape: tuple[int, int]) -> np.ndarray:
    """``r`` as a C-contiguous float64 array of ``shape`` for the kernels, or
    :class:`~qpik.errors.InvalidInputError` naming ``name``."""
    if r.__class__ is np.ndarray and r.dtype is _F64 and r.shape == shape:
        if r.flags.c_contiguous:
            return r
    arr = np.ascontiguousarray(as_real_array(name, r, f"a {shape} matrix"))
    if arr.shape != shape:
        raise InvalidInputError(f"{name} must have shape {shape}, got shape {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False)
class OrientationTask(Driven, Task):
    """Drive the tip's world rotation to ``target`` (module doc).

    :meth:`set_target`, :meth:`set_feedforward` and :meth:`set_scalable` change the task in
    place (one task for a whole run, as :class:`~qpik.tasks.PositionTask`); :meth:`with_target`
    makes a new one.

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
    _FF_SIZE: ClassVar[int] = 3
    _TARGET_SIZE: ClassVar[int] = 9

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "target", constant(check_rotation("OrientationTask.target", self.target)))
        set_(self, "gain", check_gain("OrientationTask.gain", self.gain))
        set_(self, "weight", constant(check_weight("OrientationTask.weight", self.weight, 3)))
        for name in ("feedforward", "scalable"):
            value = check_optional_vector(f"OrientationTask.{name}", getattr(self, name), 3)
            set_(self, name, constant(value))
        self._start_live()

    def set_target(self, target: object) -> None:
        """Turn the target to ``R*`` (3, 3) (a rotation, checked as by the constructor), in
        place."""
        buf = self.target.base
        if buf.__class__ is np.ndarray and buf.flags.writeable:
            set_rotation("OrientationTask.target", target, buf)
        else:
            overwrite(self, "target", check_rotation("OrientationTask.target", target))
        self._live_target()

    def compiled_spec(self, n: int) -> CompiledSpec | None:
        """The task for the compiled step (:class:`~qpik.tasks.base.CompiledSpec`); ``None``
        for a subclass with its own ``compute``."""
        if type(self).compute is not OrientationTask.compute:
            return None
        return weight_spec(KIND_ORIENTATION, self.gain, self.weight, self._live)

    def error(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        """``rotvec(R* R(q)ᵀ)`` (3,) [rad]."""
        return self._error(tip_pose(robot, q))

    def _error(self, pose: object) -> np.ndarray:
        out = np.empty(3)
        rotation_error_kernel(self.target, as_matrix("robot.pose(q)", pose, (4, 4)), out, 0)
        return out

    def compute(self, robot: Robot, q: np.ndarray) -> TaskRows:
        """``J = J_ω`` (3, n), ``u = ω* + K e``."""
        pose, jac = pose_and_jacobian(robot, q)
        u = self.gain * self._error(pose)
        if self.feedforward is not None:
            u += self.feedforward
        rows = CheckedRows if is_compiled_pass(robot) else TaskRows
        return rows(jac[3:], u, self.weight, self.scalable)
