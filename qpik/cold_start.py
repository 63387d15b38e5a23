r"""Cold start: from an arbitrary pose ``q_home`` to the trajectory's start (docs/design.md §6).

Two modes.

``static`` — the paper's procedure, reproduced. At the static time ``t = 0`` iterate

.. math::

    q_{i+1} = q_i + J_\lambda e_i + (I - J_\lambda J)\,k\,\nabla w(q_i), \qquad
    e_i = x_{start} - x(q_i),

until :math:`\|e_i\| < \varepsilon` (0.1 mm) or ``max_iterations`` (20) updates, a hard cap that
returns :attr:`ColdStartStatus.ITERATION_CAPPED`. It is an IK computation, not a motion: the arm
would still have to travel from ``q_home`` to ``q*``. In SI units the paper's ``k = 0.05``
(rad per m³/rad and iteration) moves ``q`` by ~1e-5 rad per iteration on the paper arm
(``‖∇w‖ ≈ 7e-4 m³/rad``), so the reported ``w_after`` comes from the task iterations alone.

``motion`` — the product: a physically executed move under the joint box of §5, by the online
controller :class:`qpik.motion.ColdStart` (the straight line, its timing, the task scaling, the
null space, the time cap, the joint-space fallback and the handover are documented there and in
:mod:`qpik.motion.line`). :func:`cold_start` drives it on an ideal position-controlled arm
(``q ← q + v dt``, the model's ``x(q)`` as the measurement) and returns the executed motion;
a user's own loop (a real arm, a physics simulation) calls :meth:`ColdStart.step` itself.

This module gathers the cold start's public names; they live in :mod:`qpik.motion`: the static
iterations and the result in :mod:`qpik.motion.static`, the ideal-arm driver in
:mod:`qpik.motion.ideal`, the line's inverse kinematics in :mod:`qpik.motion.line`, and the
``[cold_start]`` table in :mod:`qpik.motion.config`.
"""

from .motion.ideal import cold_start, run_motion
from .motion.line import (
    LINE_MARGIN,
    MAX_POINT_STEP,
    PLAN_RESIDUAL,
    JointLinePath,
    in_limit_ik,
    limit_aware_ik,
    line_joint_path,
    nullspace_envelope,
    smoothstep,
)
from .motion.static import (
    ColdStartResult,
    ColdStartStatus,
    cold_start_info,
    motion_result,
    static_cold_start,
)

__all__ = [
    "LINE_MARGIN",
    "MAX_POINT_STEP",
    "PLAN_RESIDUAL",
    "ColdStartResult",
    "ColdStartStatus",
    "JointLinePath",
    "cold_start",
    "cold_start_info",
    "in_limit_ik",
    "limit_aware_ik",
    "line_joint_path",
    "motion_result",
    "nullspace_envelope",
    "run_motion",
    "smoothstep",
    "static_cold_start",
]
