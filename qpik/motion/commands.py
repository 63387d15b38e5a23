r"""The terms of one cycle's command during the move (``docs/design.md`` §6, §12).

* :func:`step_drift`: the second-order drift of a step, subtracted from the feedback
  ``u = K (x_d − x̂) − d``;
* :func:`posture_term`: the null-space term ``z``, following the planned joint path and raising
  the manipulability;
* :func:`joint_move_command`: the joint-space fallback's command (an infeasible line).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .line import ENVELOPE_SHARE, JointMove, smoothstep


def step_drift(
    measure: Callable[[np.ndarray], np.ndarray],
    q: np.ndarray,
    v_prev: np.ndarray,
    x: np.ndarray,
    jac: np.ndarray,
    dt: float,
) -> np.ndarray:
    r"""Second-order drift of one step at ``v_prev`` [m/s] (zero for a linear map).

    .. math:: d = \big(x(q + v_{prev} dt) - x(q) - J(q) v_{prev} dt\big) / dt
              \approx \tfrac12 v_{prev}^T H v_{prev} dt

    ``J v`` predicts the step to first order; subtracting ``d`` from ``u`` keeps the executed
    chord of a fast move on the line instead of offsetting it by ``≈ d / K``. ``measure`` is
    the task's ``x(q)``; ``x, jac`` the model's ``x(q)`` [m] and ``J(q)`` [m/rad]; ``dt`` [s].
    """
    if not np.any(v_prev):
        return np.zeros_like(x)
    step = v_prev * dt
    return (measure(q + step) - x - jac @ step) / dt


def posture_term(
    joint_reference: Callable[[float], tuple[np.ndarray, np.ndarray]] | None,
    tau: float,
    duration: float,
    q: np.ndarray,
    *,
    posture_gain: float,
    k: float,
    grad: np.ndarray | None,
) -> np.ndarray | None:
    r"""``z = f(τ/T) (q̇_p(τ) + K_p (q_p(τ) − q)) + k ∇w(q)`` [rad/s] (None: the controller's).

    ``joint_reference`` the plan's ``τ ↦ (q_p, q̇_p)``; ``posture_gain`` ``K_p`` [1/s]; ``k``
    the null-space gain of this cycle and ``grad`` ``∇w(q)`` [m³/rad] when ``k > 0``. ``f``
    falls from 1 to 0 over the last 20 % of the path (smoothstep), so the pull towards the
    planned joint path is gone at the handover, where tracking's ``z`` takes over.
    """
    if joint_reference is None or posture_gain == 0.0:
        return None
    fall = smoothstep((1.0 - tau / duration) / ENVELOPE_SHARE) if duration > 0.0 else 0.0
    if fall == 0.0 and k == 0.0:
        return None
    q_p, dq_p = joint_reference(tau)
    z = fall * (dq_p + posture_gain * (q_p - q))
    if grad is not None:
        z = z + k * grad
    return z


def joint_move_command(
    move: JointMove, t: float, q: np.ndarray, dt: float, gain: float
) -> tuple[np.ndarray, np.ndarray]:
    r"""``(v, q_d(t + dt))``: the fallback's command [rad/s] before the box, and its next point.

    .. math:: v = (q_d(t + dt) - q_d(t)) / dt + K (q_d(t) - q)
    """
    q_d, _ = move.sample(t)
    q_next, _ = move.sample(t + dt)
    return (q_next - q_d) / dt + gain * (q_d - q), q_next
