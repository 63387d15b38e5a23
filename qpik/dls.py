r"""The closed-form damped-least-squares reference step (docs/design.md §3).

.. math::

    J_\lambda = J^T (J J^T + \lambda^2 I)^{-1}, \qquad
    v_{dls} = J_\lambda u + (I - J_\lambda J) z .

The projector is the **damped** one, :math:`I - J_\lambda J = \lambda^2 (J^T J + \lambda^2 I)^{-1}`,
which makes :math:`v_{dls}` the exact minimiser of
:math:`\tfrac12\|J v - u\|^2 + \tfrac12\lambda^2\|v - z\|^2` (docs/design.md §4).
"""

from __future__ import annotations

import numpy as np

from ._validation import check_matrix, check_scalar, check_vector


def dls_step(
    J: np.ndarray,
    u: np.ndarray,
    damping: float,
    z: np.ndarray | None = None,
) -> np.ndarray:
    r"""Closed-form damped least-squares step with a damped null-space term.

    Parameters
    ----------
    J : (m, n) array
        Task Jacobian, any ``m`` (3 position rows [m/rad], 6 pose rows, stacked tasks...).
    u : (m,) array
        Task-space velocity command (units of ``J`` per second).
    damping : float
        Damping :math:`\lambda \ge 0` [m] (units of ``J``).
    z : (n,) array, optional
        Secondary joint velocity [rad/s] projected by :math:`I - J_\lambda J`; zero if omitted.

    Returns
    -------
    v : (n,) array
        :math:`J_\lambda u + (I - J_\lambda J) z` [rad/s].
    """
    J = check_matrix("J", J, (None, None))
    m, n = J.shape
    u = check_vector("u", u, m)
    lam = check_scalar("damping", damping, low=0.0)
    z = np.zeros(n) if z is None else check_vector("z", z, n)
    return dls_unchecked(J, u, lam, z)


#: ``max |J|`` outside ``[1/RESCALE, RESCALE]`` is scaled to 1 first (no overflow of ``J Jᵀ``)
RESCALE = 1e100


def dls_unchecked(J: np.ndarray, u: np.ndarray, lam: float, z: np.ndarray) -> np.ndarray:
    """Unchecked :func:`dls_step`: ``z + J_λ (u − J z)`` (the same formula, one solve).

    ``J Jᵀ + λ² I`` (m × m, any task dimension ``m``) is singular only for ``λ = 0`` at a
    singular configuration; there the minimum-norm solution of the m × m system is used,
    which gives the undamped pseudo-inverse step ``z + J⁺ (u − J z)`` (the ``λ → 0`` limit),
    never an exception. Rows of extreme size (``max |J|`` beyond :data:`RESCALE` or below its
    inverse, e.g. a user task's ``1e200 J``) are scaled first: ``J/s``, ``u/s``, ``λ/s`` give
    the same step, without overflow. If the step is still not finite, the step is ``z``: the
    command never contains NaN or inf, and no LAPACK routine is handed a non-finite matrix.
    """
    with np.errstate(all="ignore"):
        peak = float(np.abs(J).max()) if J.size else 0.0
        if not np.isfinite(peak) or peak == 0.0:
            return z.copy()  # J = 0: the step is z (J_λ = 0)
        if peak > RESCALE or peak < 1.0 / RESCALE:
            J, u, lam = J / peak, u / peak, lam / peak
        a = J @ J.T
        a[np.diag_indices_from(a)] += lam * lam
        r = u - J @ z
        if not (np.isfinite(a).all() and np.isfinite(r).all()):
            return z.copy()
        try:
            y = np.linalg.solve(a, r)
        except np.linalg.LinAlgError:
            y = None
        if y is None or not np.all(np.isfinite(y)):
            # singular or numerically singular (e.g. a subnormal J): minimum-norm solution
            y = np.linalg.lstsq(a, r, rcond=None)[0]
        v = z + J.T @ y
    if not np.all(np.isfinite(v)):  # nothing finite to be had from J: keep the secondary motion
        return z.copy()
    return v


#: the name :mod:`qpik.controller.qp_controller` imports
_dls = dls_unchecked
