r"""Serial chains of revolute joints described by Denavit–Hartenberg tables.

Two conventions are supported:

* ``"standard"`` (distal, Spong/Craig-1st): link ``i`` is
  :math:`T_i = R_z(\theta_i)\,T_z(d_i)\,T_x(a_i)\,R_x(\alpha_i)` and joint ``i`` turns about the
  :math:`z` axis of frame ``i-1``;
* ``"modified"`` (proximal, Craig): link ``i`` is
  :math:`T_i = R_x(\alpha_{i-1})\,T_x(a_{i-1})\,R_z(\theta_i)\,T_z(d_i)` and joint ``i`` turns
  about the :math:`z` axis of frame ``i``. The Franka Panda is published in this form.

In both, :math:`\theta_i = q_i + \text{offset}_i`. Lengths are in metres and angles in radians.
The end effector is ``base @ T_1 ... T_n @ tool``.

Kinematics
----------
With :math:`z_j` the world axis of joint ``j``, :math:`p_j` a point on it and :math:`p_e` the
end-effector position, the position Jacobian column is :math:`J_j = z_j \times (p_e - p_j)`.
The kinematic Hessian :math:`H_{ij} = \partial J_j / \partial q_i` of a revolute chain is

.. math::

    H_{ij} = z_{\min(i,j)} \times J_{\max(i,j)},

(for :math:`i < j` by the Jacobi identity on :math:`\partial z_j/\partial q_i = z_i \times z_j`;
for :math:`i \ge j` because only :math:`p_e` moves). The manipulability
:math:`w = \sqrt{\det(J J^T)}` has the analytic gradient

.. math::

    \frac{\partial w}{\partial q_j} = w \,\mathrm{tr}\!\left((J J^T)^{-1} H_j J^T\right)
    = \sum_k \Big(\prod_{l \ne k} \sigma_l\Big)\, u_k^T H_j v_k ,

the second form (singular values :math:`\sigma_k` of :math:`J` with singular vectors
:math:`u_k, v_k`) staying finite at singular configurations, where it gives the one-sided
derivative that points away from the singularity.

One compiled forward pass (:func:`qpik.compiled.kinematics.tip_kinematics_packed`) gives the
pose, the world Jacobian ``[J_v; J_ω]`` (:math:`J_{\omega,j} = z_j`), ``w`` and ``∇w``
(:func:`qpik.compiled.dh_kernels.manipulability_gradient`, finite at singularities); every method
derives from it (:mod:`qpik.robots.tip`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validation import as_real_array, check_vector, short_repr
from ..compiled import tree_kernels
from ..compiled.chain_arrays import DHArrays, chain_kinematics
from ..compiled.dh_kernels import HAVE_NUMBA
from ..compiled.kinematics import KIND_DH
from ..errors import InvalidInputError
from .frames import FramesMixin, LinkFrames, dh_frames
from .limits import JointLimits
from .tip import CachedKinematics, TipCache

CONVENTIONS = ("standard", "modified")
MAX_LENGTH = 100.0  # [m], largest |d|, |a| of a DH row and largest base/tool translation
MAX_ANGLE = 1e3  # [rad], largest |alpha|, |offset| of a DH row


@dataclass(frozen=True)
class DHRow:
    """One row of a DH table: ``d`` [m], ``a`` [m], ``alpha`` [rad], ``offset`` [rad]."""

    d: float
    a: float
    alpha: float
    offset: float = 0.0


def _rx(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def _check_transform(name: str, t: object) -> np.ndarray:
    """A rigid 4x4 transform with a translation of at most :data:`MAX_LENGTH`, or raise."""
    arr = as_real_array(name, t, "a 4x4 homogeneous transform")
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(
            f"{name} must be a finite 4x4 homogeneous transform, got shape {arr.shape}: "
            f"{short_repr(arr)}"
        )
    r = arr[:3, :3]
    rigid = np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.linalg.det(r) > 0.0
    if not rigid or not np.allclose(arr[3], [0, 0, 0, 1]):
        raise InvalidInputError(
            f"{name} must be a rigid transform (rotation block orthonormal with det +1, last row "
            f"0 0 0 1), got {short_repr(arr)}"
        )
    if np.max(np.abs(arr[:3, 3])) > MAX_LENGTH:
        raise InvalidInputError(
            f"{name} translation must be within {MAX_LENGTH:g} m on each axis, got "
            f"{short_repr(arr[:3, 3])} m"
        )
    return arr.copy()


def _check_row(i: int, row: DHRow | Sequence[float]) -> DHRow:
    """DH row ``i`` as floats: lengths within :data:`MAX_LENGTH`, angles within
    :data:`MAX_ANGLE`, or an error naming the row, the entry and the valid range."""
    if isinstance(row, DHRow):
        vals: list[object] = [row.d, row.a, row.alpha, row.offset]
    else:
        vals = list(row)
        if len(vals) not in (3, 4):
            raise InvalidInputError(
                f"DH row {i} must be (d, a, alpha[, offset]), got {len(vals)} values: {vals!r}"
            )
        vals += [0.0] * (4 - len(vals))
    arr = as_real_array(f"DH row {i}", vals, "numeric: (d, a, alpha[, offset])")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"DH row {i} must be finite, got {vals!r}")
    for k, (key, limit, unit) in enumerate(
        (
            ("d", MAX_LENGTH, "m"),
            ("a", MAX_LENGTH, "m"),
            ("alpha", MAX_ANGLE, "rad"),
            ("offset", MAX_ANGLE, "rad"),
        )
    ):
        if abs(arr[k]) > limit:
            raise InvalidInputError(
                f"DH row {i}: {key}={float(arr[k])!r} {unit} is out of range; valid: "
                f"|{key}| <= {limit:g} {unit}"
            )
    return DHRow(*map(float, arr))


class DHChain(CachedKinematics, FramesMixin):
    """A serial chain of revolute joints from a DH table.

    Parameters
    ----------
    rows : sequence of DHRow, or of (d, a, alpha[, offset]) tuples
        The table, one row per joint. Lengths [m] with ``|d|, |a| <= 100`` (``MAX_LENGTH``),
        angles [rad] with ``|alpha|, |offset| <= 1e3`` (``MAX_ANGLE``).
    limits : JointLimits
        Joint limits of the ``n`` joints.
    convention : {"standard", "modified"}
        DH convention of ``rows`` (see module docstring).
    base, tool : (4, 4) arrays, optional
        Fixed rigid transforms before the first and after the last link (translations within
        ``MAX_LENGTH`` = 100 m per axis).
    name : str
        A label for reports.
    """

    def __init__(
        self,
        rows: Sequence[DHRow | Sequence[float]],
        limits: JointLimits,
        *,
        convention: str = "standard",
        base: np.ndarray | None = None,
        tool: np.ndarray | None = None,
        name: str = "dh_chain",
    ) -> None:
        if convention not in CONVENTIONS:
            raise InvalidInputError(f"convention must be one of {CONVENTIONS}, got {convention!r}")
        if len(rows) == 0:
            raise InvalidInputError("DH table must have at least one row, got 0 rows")
        parsed = [_check_row(i, row) for i, row in enumerate(rows)]
        if not isinstance(limits, JointLimits):
            raise InvalidInputError(f"limits must be a JointLimits, got {type(limits).__name__}")
        if limits.n != len(parsed):
            raise InvalidInputError(
                f"limits are for {limits.n} joints but the DH table has {len(parsed)} rows"
            )
        self.rows: tuple[DHRow, ...] = tuple(parsed)
        self.limits = limits
        self.convention = convention
        self.base = np.eye(4) if base is None else _check_transform("base", base)
        self.tool = np.eye(4) if tool is None else _check_transform("tool", tool)
        self.name = name
        tab = np.array([[r.d, r.a, r.alpha, r.offset] for r in self.rows])
        self._d, self._a, self._alpha, self._offset = tab.T.copy()
        self._cos_alpha, self._sin_alpha = np.cos(self._alpha), np.sin(self._alpha)
        self._params = DHArrays.from_chain(self).packed()
        self._tip = TipCache(self._params, KIND_DH, HAVE_NUMBA, self.check_q)
        kernels = tree_kernels.compiled_kernels() if HAVE_NUMBA else tree_kernels.plain_kernels()
        self._hessian_kernel = kernels.position_hessian

    # ------------------------------------------------------------------ basics
    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.rows)

    def __repr__(self) -> str:
        return f"DHChain(name={self.name!r}, n={self.n}, convention={self.convention!r})"

    def with_limits(self, limits: JointLimits) -> DHChain:
        """Return a copy of this chain with other joint limits."""
        return DHChain(
            self.rows,
            limits,
            convention=self.convention,
            base=self.base,
            tool=self.tool,
            name=self.name,
        )

    def check_q(self, q: object, name: str = "q") -> np.ndarray:
        """Validate a joint vector: shape ``(n,)``, finite."""
        return check_vector(name, q, self.n)

    def link_transform(self, i: int, theta: float) -> np.ndarray:
        """Transform of link ``i`` (0-based) at joint angle ``theta`` = ``q_i + offset_i``."""
        r = self.rows[i]
        if self.convention == "standard":
            return _rz(theta) @ _trans(0, 0, r.d) @ _trans(r.a, 0, 0) @ _rx(r.alpha)
        return _rx(r.alpha) @ _trans(r.a, 0, 0) @ _rz(theta) @ _trans(0, 0, r.d)

    # ------------------------------------------------------------- kinematics
    def _links(self, theta: np.ndarray) -> np.ndarray:
        """All link transforms (n, 4, 4) at joint angles ``theta``, built at once."""
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = self._cos_alpha, self._sin_alpha
        a, d = self._a, self._d
        links = np.zeros((self.n, 4, 4))
        links[:, 3, 3] = 1.0
        if self.convention == "standard":
            links[:, 0, 0], links[:, 0, 1], links[:, 0, 2], links[:, 0, 3] = (
                ct,
                -st * ca,
                st * sa,
                a * ct,
            )
            links[:, 1, 0], links[:, 1, 1], links[:, 1, 2], links[:, 1, 3] = (
                st,
                ct * ca,
                -ct * sa,
                a * st,
            )
            links[:, 2, 1], links[:, 2, 2], links[:, 2, 3] = sa, ca, d
        else:
            links[:, 0, 0], links[:, 0, 1], links[:, 0, 3] = ct, -st, a
            links[:, 1, 0], links[:, 1, 1], links[:, 1, 2], links[:, 1, 3] = (
                st * ca,
                ct * ca,
                -sa,
                -d * sa,
            )
            links[:, 2, 0], links[:, 2, 1], links[:, 2, 2], links[:, 2, 3] = (
                st * sa,
                ct * sa,
                ca,
                d * ca,
            )
        return links

    def _frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint axes ``z`` (n, 3), points on them ``p`` (n, 3), end-effector pose (4, 4)."""
        k = chain_kinematics(self._params, q)
        return k.axes, k.points, k.transform()

    def body_frames(self, q: object) -> LinkFrames:
        """The bodies' world frames, joint axes and points at ``q`` (:mod:`qpik.robots.frames`:
        body ``i`` is DH frame ``i``)."""
        q = self.check_q(q)
        links = self._links(q + self._offset)
        return dh_frames(links, self.base, self.convention == "modified")

    def transform(self, q: object) -> np.ndarray:
        """End-effector pose ``T(q)`` (4, 4) in the base frame: the same as :meth:`pose`."""
        return self.pose(q)

    def link_frames(self, q: object) -> np.ndarray:
        """World transforms along the chain at ``q`` (n + 2, 4, 4) [m]: ``base``, then
        ``base T_1 ... T_i`` for ``i = 1..n`` (the DH frames of the convention), then the tip
        ``base T_1 ... T_n tool`` (= :meth:`pose`). Their origins are the points a drawing of
        the arm joins by its links (standard: frame ``i`` is on joint ``i + 1``'s axis;
        modified: on joint ``i``'s)."""
        poses = self.body_frames(q).poses  # base, base T_1, ..., base T_1 ... T_n
        return np.concatenate([poses, (poses[-1] @ self.tool)[None]])

    def hessian(self, q: object) -> np.ndarray:
        r"""Kinematic Hessian ``H`` (n, 3, n) with ``H[i] = ∂J/∂q_i`` [m/rad²].

        :math:`H[i][:, j] = z_{\min(i,j)} \times J_{\max(i,j)}`
        (:func:`qpik.compiled.tree_kernels.position_hessian` on the world Jacobian ``[J; z^T]``).
        """
        out = np.empty((self.n, 3, self.n))
        self._hessian_kernel(np.array(self._tip(q).jacobian), out)
        return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (``np.cross`` without its per-call overhead)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _w_and_grad(jac: np.ndarray, hess: np.ndarray) -> tuple[float, np.ndarray]:
    """``w`` and ``∇w``: trace form when well conditioned, singular-value form near singularity."""
    if jac.shape[1] < jac.shape[0]:  # rank J <= n < m: w = 0 identically, and so is ∇w
        return 0.0, np.zeros(jac.shape[1])
    a = jac @ jac.T
    det = float(np.linalg.det(a))
    scale = float(np.trace(a)) / a.shape[0]
    if det > 1e-12 * scale ** a.shape[0]:
        w = float(np.sqrt(det))
        # ∂w/∂q_j = w tr(A⁻¹ H_j Jᵀ) = w Σ_ab H_j[a, b] (A⁻¹ J)[a, b]
        return w, w * np.einsum("jab,ab->j", hess, np.linalg.solve(a, jac))
    u, s, vt = np.linalg.svd(jac, full_matrices=False)  # u (m,k), s (k,), vt (k,n)
    k = s.shape[0]
    # prod_{l != k} sigma_l without division, exact at sigma_k = 0
    others = np.array([np.prod(np.delete(s, i)) for i in range(k)])
    dsig = np.einsum("ak,jab,kb->jk", u, hess, vt)  # dsigma_k/dq_j = u_k^T H_j v_k
    return float(np.prod(s)), dsig @ others


def manipulability_gradient_from(jac: np.ndarray, hess: np.ndarray) -> np.ndarray:
    """``∇w`` (n,) from a Jacobian (m, n) and kinematic Hessian (n, m, n), in numpy (the module
    docstring's trace and singular-value forms): for a Hessian of any joint order
    (:class:`~qpik.robots.mujoco.MujocoRobot`), and the tests' reference of the compiled
    kernel the chains run."""
    return _w_and_grad(jac, hess)[1]
