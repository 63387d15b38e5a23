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
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validation import check_vector
from ..errors import InvalidInputError
from .limits import JointLimits

CONVENTIONS = ("standard", "modified")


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
    arr = np.asarray(t, dtype=float)
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be a finite 4x4 homogeneous transform")
    r = arr[:3, :3]
    rigid = np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.linalg.det(r) > 0.0
    if not rigid or not np.allclose(arr[3], [0, 0, 0, 1]):
        raise InvalidInputError(
            f"{name} must be a rigid transform (rotation block orthonormal with det +1, last row "
            f"0 0 0 1), got\n{arr}"
        )
    return arr


class DHChain:
    """A serial chain of revolute joints from a DH table.

    Parameters
    ----------
    rows : sequence of DHRow, or of (d, a, alpha[, offset]) tuples
        The table, one row per joint. Lengths [m], angles [rad].
    limits : JointLimits
        Joint limits of the ``n`` joints.
    convention : {"standard", "modified"}
        DH convention of ``rows`` (see module docstring).
    base, tool : (4, 4) arrays, optional
        Fixed transforms before the first and after the last link.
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
        parsed = []
        for i, row in enumerate(rows):
            if not isinstance(row, DHRow):
                vals = list(row)
                if len(vals) not in (3, 4):
                    raise InvalidInputError(
                        f"DH row {i} must be (d, a, alpha[, offset]), got {len(vals)} values: "
                        f"{vals!r}"
                    )
                row = DHRow(*vals)
            try:
                arr = np.array([row.d, row.a, row.alpha, row.offset], dtype=float)
            except (TypeError, ValueError) as exc:
                raise InvalidInputError(f"DH row {i} must be numeric, got {row!r}") from exc
            if not np.all(np.isfinite(arr)):
                raise InvalidInputError(f"DH row {i} must be finite, got {row!r}")
            parsed.append(DHRow(*map(float, arr)))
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
    def _frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint axes ``z`` (n, 3), points on them ``p`` (n, 3), end-effector pose (4, 4)."""
        n = self.n
        theta = q + self._offset
        z = np.empty((n, 3))
        p = np.empty((n, 3))
        t = self.base.copy()
        standard = self.convention == "standard"
        for i in range(n):
            ct, st = np.cos(theta[i]), np.sin(theta[i])
            ca, sa = np.cos(self._alpha[i]), np.sin(self._alpha[i])
            a, d = self._a[i], self._d[i]
            if standard:
                z[i] = t[:3, 2]
                p[i] = t[:3, 3]
                link = np.array(
                    [
                        [ct, -st * ca, st * sa, a * ct],
                        [st, ct * ca, -ct * sa, a * st],
                        [0.0, sa, ca, d],
                        [0.0, 0.0, 0.0, 1.0],
                    ]
                )
                t = t @ link
            else:
                link = np.array(
                    [
                        [ct, -st, 0.0, a],
                        [st * ca, ct * ca, -sa, -d * sa],
                        [st * sa, ct * sa, ca, d * ca],
                        [0.0, 0.0, 0.0, 1.0],
                    ]
                )
                t = t @ link
                z[i] = t[:3, 2]
                p[i] = t[:3, 3]
        return z, p, t @ self.tool

    def transform(self, q: object) -> np.ndarray:
        """End-effector pose ``T(q)`` (4, 4) in the base frame."""
        return self._frames(self.check_q(q))[2]

    def position(self, q: object) -> np.ndarray:
        """End-effector position ``x(q)`` (3,) [m]."""
        return self._frames(self.check_q(q))[2][:3, 3].copy()

    def _jac(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z, p, t = self._frames(q)
        pe = t[:3, 3]
        jac = np.cross(z, pe - p).T  # (3, n)
        return jac, z, pe

    def jacobian(self, q: object) -> np.ndarray:
        """Position Jacobian ``J(q) = ∂x/∂q`` (3, n) [m/rad]."""
        return self._jac(self.check_q(q))[0]

    def position_and_jacobian(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """``(x(q), J(q))`` from one forward pass."""
        jac, _, pe = self._jac(self.check_q(q))
        return pe.copy(), jac

    def hessian(self, q: object) -> np.ndarray:
        r"""Kinematic Hessian ``H`` (n, 3, n) with ``H[i] = ∂J/∂q_i`` [m/rad²].

        :math:`H[i][:, j] = z_{\min(i,j)} \times J_{\max(i,j)}`.
        """
        jac, z, _ = self._jac(self.check_q(q))
        return _hessian(jac, z)

    def manipulability(self, q: object) -> float:
        """Yoshikawa manipulability ``w = sqrt(det(J Jᵀ))`` [m³]."""
        jac = self.jacobian(q)
        return float(np.sqrt(max(np.linalg.det(jac @ jac.T), 0.0)))

    def manipulability_gradient(self, q: object) -> np.ndarray:
        """Analytic gradient ``∇w(q)`` (n,) [m³/rad] from the kinematic Hessian.

        Uses the singular-value form (see module docstring), finite at singularities.
        """
        jac, z, _ = self._jac(self.check_q(q))
        return manipulability_gradient_from(jac, _hessian(jac, z))

    def kinematics(self, q: object) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """``(x, J, w, ∇w)`` from one forward pass: what a controller step needs."""
        jac, z, pe = self._jac(self.check_q(q))
        w, grad = _w_and_grad(jac, _hessian(jac, z))
        return pe.copy(), jac, w, grad


def _hessian(jac: np.ndarray, z: np.ndarray) -> np.ndarray:
    n = jac.shape[1]
    h = np.empty((n, 3, n))
    cols = jac.T  # (n, 3)
    for i in range(n):
        for j in range(n):
            lo, hi = (i, j) if i <= j else (j, i)
            h[i, :, j] = np.cross(z[lo], cols[hi])
    return h


def _w_and_grad(jac: np.ndarray, hess: np.ndarray) -> tuple[float, np.ndarray]:
    m, n = jac.shape
    if n < m:  # J Jᵀ (m x m) has rank <= n < m: w = 0 identically, and so is its gradient
        return 0.0, np.zeros(n)
    u, s, vt = np.linalg.svd(jac, full_matrices=False)  # u (3,k), s (k,), vt (k,n)
    k = s.shape[0]
    w = float(np.prod(s))
    # prod_{l != k} sigma_l, computed without division so it is exact at sigma_k = 0
    others = np.array([np.prod(np.delete(s, i)) for i in range(k)])
    # dsigma_k/dq_j = u_k^T H_j v_k
    dsig = np.einsum("ak,jab,kb->jk", u, hess, vt)  # (n, k)
    return w, dsig @ others


def manipulability_gradient_from(jac: np.ndarray, hess: np.ndarray) -> np.ndarray:
    """``∇w`` (n,) from a Jacobian (m, n) and kinematic Hessian (n, m, n)."""
    return _w_and_grad(jac, hess)[1]
