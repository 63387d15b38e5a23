r"""The phase-plane problem of :func:`~qpik.motion.timing.time_optimal` and its two passes.

Method (TOPP-RA, Pham & Pham 2018, solved exactly)
--------------------------------------------------
On a grid ``s_0 < … < s_N`` with steps ``Δ_i`` the state is ``x_i = ṡ_i²`` and the control
``u_i = s̈`` is constant on ``[s_i, s_{i+1}]``, so ``x_{i+1} = x_i + 2Δ_i u_i``. The velocity limits
give ``x_i ≤ min_j v_j² / q_j'(s_i)²``; the acceleration limits, imposed at both ends of each
interval (toppra's *interpolation* scheme: at ``s_i`` with ``x_i``, at ``s_{i+1}`` with
``x_i + 2Δ_i u_i``) and at its midpoint (with ``x_i + Δ_i u_i``, so that a path whose ``q''``
turns quickly within an interval does not bulge past the limit between grid points), are
``3n`` rows ``|A_k u_i + B_k x_i| ≤ C_k`` (:func:`phase_plane_grid`).
Each row with ``A_k ≠ 0`` bounds ``u`` between ``−α_k − β_k x`` and ``α_k − β_k x``
(``α_k = C_k/|A_k|``, ``β_k = B_k/A_k``), so every "LP" of TOPP-RA is a 2-D problem solved in
closed form by intersecting half-lines in ``x``:

1. backward, the controllable sets ``K_i = [0, h_i]``, ``h_N = 0`` (rest at the end): ``h_i`` is
   the largest ``x`` with ``max_k(−α_k − β_k x) ≤ min_k(α_k − β_k x)`` (the rows are compatible:
   ``x ≤ (α_k + α_l)/(β_l − β_k)`` for ``β_l > β_k``) from which some admissible ``u`` lands in
   ``[0, h_{i+1}]`` (``x + 2Δ_i(−α_k − β_k x) ≤ h_{i+1}`` and ``x + 2Δ_i(α_k − β_k x) ≥ 0``);
2. forward, greedily, ``u_i = min(min_k(α_k − β_k x_i), (h_{i+1} − x_i)/(2Δ_i))`` from
   ``x_0 = sdot_start²`` (clamped to ``h_0``: status
   :attr:`~qpik.motion.timing.TimingStatus.START_CLAMPED`).

This is the bang-bang phase-plane solution (Bobrow): maximum ``s̈`` until the backward
maximum-deceleration curve or the velocity-limit curve is met, then along it. The time between
grid points is ``2Δ_i / (ṡ_i + ṡ_{i+1})``. It converges to the same duration as ``toppra``
(``tests/test_timing.py`` checks it on arm paths and random ones).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

numba: ModuleType | None  # None without the optional extra qpik[fast]
try:
    import numba
except ImportError:
    numba = None

#: joint path slope below which a joint is treated as not moving along the path [rad/m]
TINY_SLOPE = 1e-12


def _jit(fn: Any) -> Any:
    """``numba.njit`` when numba is installed; else the function itself (plain Python). Both
    have ``.py_func``, the plain source."""
    if numba is None:
        fn.py_func = fn
        return fn
    return numba.njit(cache=True, error_model="numpy")(fn)


@dataclass(frozen=True)
class PhasePlaneGrid:
    """The discretised problem of :func:`time_optimal`: rows ``|A u_i + B x_i| ≤ C`` per interval.

    Attributes
    ----------
    s : (N + 1,) array
        Grid [m].
    a_coef, b_coef : (N, 3n) arrays
        ``A`` [rad/m] and ``B`` [rad/m²] of interval ``i``: the acceleration of every joint at
        ``s_i`` (rows ``0..n−1``: ``q'(s_i)``, ``q''(s_i)``), at the midpoint ``s_m`` where
        ``x = x_i + Δ_i u`` (rows ``n..2n−1``: ``q'(s_m) + Δ_i q''(s_m)``, ``q''(s_m)``) and at
        ``s_{i+1}`` (rows ``2n..3n−1``: ``q'(s_{i+1}) + 2Δ_i q''(s_{i+1})``, ``q''(s_{i+1})``).
    bound : (3n,) array
        ``C = (a_max, a_max, a_max)`` [rad/s²].
    x_velocity : (N + 1,) array
        ``min_j v_j² / q_j'(s_i)²`` [m²/s²], the velocity-limit curve in ``x = ṡ²``.
    """

    s: np.ndarray
    a_coef: np.ndarray
    b_coef: np.ndarray
    bound: np.ndarray
    x_velocity: np.ndarray


def phase_plane_grid(
    s: np.ndarray,
    d1: np.ndarray,
    d2: np.ndarray,
    d1_mid: np.ndarray,
    d2_mid: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
) -> PhasePlaneGrid:
    """Build the rows of the interpolation scheme (module doc) from ``q'``, ``q''``.

    Parameters
    ----------
    s : (N + 1,) array
        Increasing grid [m].
    d1, d2 : (N + 1, n) arrays
        ``q'(s_i)`` [rad/m] and ``q''(s_i)`` [rad/m²].
    d1_mid, d2_mid : (N, n) arrays
        The same at the interval midpoints ``(s_i + s_{i+1})/2``.
    v_max, a_max : (n,) arrays
        Limits [rad/s], [rad/s²].
    """
    delta = np.diff(s)[:, None]
    a_coef = np.hstack([d1[:-1], d1_mid + delta * d2_mid, d1[1:] + 2.0 * delta * d2[1:]])
    b_coef = np.hstack([d2[:-1], d2_mid, d2[1:]])
    slope = np.maximum(np.abs(d1), TINY_SLOPE)
    x_velocity = np.min((v_max / slope) ** 2, axis=1)
    return PhasePlaneGrid(s, a_coef, b_coef, np.tile(a_max, 3), x_velocity)


@_jit
def controllable(alpha, beta, x_cap, delta):
    """Backward pass: ``h_i``, the top of the controllable set ``K_i = [0, h_i]`` (module doc)."""
    n_int, m = alpha.shape
    hi = np.empty(n_int + 1)
    hi[n_int] = 0.0
    for i in range(n_int - 1, -1, -1):
        h = 2.0 * delta[i]
        bound = x_cap[i]
        for k in range(m):
            for r in range(m):
                db = beta[i, r] - beta[i, k]
                if db > 0.0:
                    bound = min(bound, (alpha[i, r] + alpha[i, k]) / db)
            c = 1.0 - h * beta[i, k]
            if c > 0.0:
                bound = min(bound, (hi[i + 1] + h * alpha[i, k]) / c)
            elif c < 0.0:
                bound = min(bound, h * alpha[i, k] / -c)
        hi[i] = max(bound, 0.0)
    return hi


@_jit
def forward(alpha, beta, hi, delta, x0):
    """Forward pass: the greedy ``x_i = ṡ_i²`` and ``u_i = s̈`` inside the controllable sets."""
    n_int, m = alpha.shape
    x = np.empty(n_int + 1)
    u = np.empty(n_int)
    x[0] = x0
    for i in range(n_int):
        h = 2.0 * delta[i]
        xi = x[i]
        up = (hi[i + 1] - xi) / h
        lo = -np.inf
        for k in range(m):
            up = min(up, alpha[i, k] - beta[i, k] * xi)
            lo = max(lo, -alpha[i, k] - beta[i, k] * xi)
        up = max(up, lo)  # rounding at the edge of the controllable set
        xn = xi + h * up
        if xn < 0.0:
            xn = 0.0
        x[i + 1] = xn
        u[i] = (xn - xi) / h
    return x, u
