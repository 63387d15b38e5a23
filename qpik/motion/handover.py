r"""The handover from the move to tracking (``docs/design.md`` §6, §12).

Tracking starts in the cycle the move ends, from the current state, with
``u = ẋ_r + K (x_r − x̂)`` on the trajectory with its clock ramped in from rest
(``x_r(t) = x(σ(t))``, :func:`~qpik.trajectory.ramp_clock`, ``ramp_time``:
:func:`ramped_reference`). ``λ`` and ``k`` move from their cold-start values to the
controller's own over ``blend_time`` (:func:`blended_gains`): smoothly (``"smooth"``,
smoothstep; the null-space envelope falls to zero at the end of the move) or linearly
(``"linear"``, the paper's interpolation from the cold-start ``k``). Every command is the QP's,
inside the joint box at ``(q, v_prev, a_prev)``: the velocity is continuous,
``|Δv| ≤ a_max dt``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import all_finite, as_real_array, both_finite, short_repr
from ..errors import InvalidInputError
from ..trajectory import ramp_clock
from .line import smoothstep

HANDOVERS = ("smooth", "linear")
_F64 = np.dtype(np.float64)


def ramped_reference(trajectory: Any, t: float, ramp_time: float) -> tuple[np.ndarray, np.ndarray]:
    r"""``(x_r, ẋ_r)`` [m], [m/s] of ``trajectory`` on the ramped clock at ``t`` [s].

    .. math:: x_r(t) = x(σ(t)), \qquad \dot x_r(t) = \dot x(σ(t))\,\dot σ(t)
    """
    sig, dsig, _ = ramp_clock(t, ramp_time)
    ref = trajectory.sample(sig)
    x, xdot = checked_reference(trajectory, t, sig, ref.position, ref.velocity)
    return x, xdot * dsig


def checked_reference(
    trajectory: Any, t: float, sig: float, position: object, velocity: object
) -> tuple[np.ndarray, np.ndarray]:
    """``(position, velocity)`` of ``trajectory.sample(sig)`` as float arrays, or
    :class:`~qpik.errors.InvalidInputError` naming the trajectory, the tracking time ``t``
    [s] and the path time ``sig`` [s] when they are not real and finite."""
    if (
        isinstance(position, np.ndarray)
        and isinstance(velocity, np.ndarray)
        and position.dtype is _F64
        and velocity.dtype is _F64
        and both_finite(position, velocity)
    ):
        return position, velocity  # the per-cycle case: float arrays, two products
    name = f"trajectory {type(trajectory).__name__}.sample({sig:.6g}) at t = {t:.6g} s"
    x = as_real_array(f"{name}: position", position)
    xdot = as_real_array(f"{name}: velocity", velocity)
    if not (all_finite(x) and all_finite(xdot)):
        raise InvalidInputError(
            f"{name} returned a non-finite reference: position {short_repr(x)}, velocity "
            f"{short_repr(xdot)}"
        )
    return x, xdot


def blended_gains(
    t: float,
    *,
    blend_time: float,
    handover: str,
    start: tuple[float, float],
    end: tuple[float, float],
) -> tuple[float | None, float | None]:
    r"""``(λ, k)`` at ``t`` [s] after the handover (None, None once the blend is over).

    .. math:: (λ, k) = (λ_0, k_0) + h(t/T_b)\,\big((λ_1, k_1) - (λ_0, k_0)\big)

    ``h`` the smoothstep (``"smooth"``, where ``k_0 = 0``: the null-space envelope fell to zero)
    or the identity (``"linear"``, ``k_0`` the cold-start gain); ``start = (λ_0, k_move)``
    [m], [rad/s per m³/rad] and ``end = (λ_1, k_1)`` the controller's own.
    """
    if t >= blend_time or blend_time <= 0.0:
        return None, None
    lam0 = start[0]
    k0 = start[1] if handover == "linear" else 0.0
    u = t / blend_time
    h = smoothstep(u) if handover == "smooth" else min(max(u, 0.0), 1.0)
    return lam0 + (end[0] - lam0) * h, k0 + (end[1] - k0) * h
