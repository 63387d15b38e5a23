r"""Per-step IK controllers: the damped task-priority QP and its closed-form reference.

Both controllers take a step in one of two forms:

* **tasks** — ``step(q, v_prev, tasks=[...], limits=(...))``: a flat list of tasks is one
  weighted level, a list of lists are strict levels, the first highest (:mod:`qpik.hierarchy`
  says how each level is solved and where ``λ`` and ``z`` enter); ``limits`` add rows
  ``G v ≤ h`` (:mod:`qpik.limits`) under the joint box.
* **u** — ``step(q, v_prev, u, z=None)``: one position task with the given task velocity
  ``u`` (3,) [m/s] (for example ``ẋ_d + K (x_d − x̂)``), or one pose task with the twist
  ``u`` (6,) [m/s, rad/s] (linear first, world frame, on the Jacobian ``[J_v; J_ω]`` of
  ``robot.pose_jacobian``), plus the null-space term ``z`` (n,) [rad/s] (``None`` means
  ``z = k ∇w(q)`` with ``k = config.nullspace_gain``); it is the tasks form with one
  :class:`~qpik.tasks.PositionTask` (or pose task) and a
  :class:`~qpik.tasks.ManipulabilityTask`, strict when ``config.priority == "strict"``.

``q`` is the joint position the command integrates from [rad] (the commanded position of a
position-controlled arm) and ``v_prev`` the previous command [rad/s].

:class:`QPController` solves the QP of :mod:`qpik.qp` under the never-empty joint box of
:mod:`qpik.bounds` and never returns a command outside that box or a non-finite one. If the solver
fails (raises, reports failure, returns NaN or a point outside the box), it falls back to the
closed-form step of the first level scaled uniformly into the box about the box point nearest
zero, ``v = c + α (v_dls − c)`` with the largest ``α ∈ [0, 1]`` that fits, and says so in the
status (a lower strict stage failing keeps the last solved stage instead).
:class:`DLSController` is the unbounded closed-form reference path. Both flag unreachable
commands (:mod:`qpik.step`).

The package: :mod:`~qpik.controller.base` (what both controllers share: the checks of a step's
inputs, the limit rows, the levels), :mod:`~qpik.controller.qp_controller` and
:mod:`~qpik.controller.dls_controller`; the compiled steps they hand over to are chosen in
:mod:`qpik.hotpath` (drivers in :mod:`qpik.engine`).
"""

from ..step import (
    ACTIVE_TOL,
    BOX_VIOLATION_TOL,
    PRESSED_TOL,
    UNREACHABLE_RATIO,
    LevelReport,
    StepResult,
    StepStatus,
    scale_into_box,
    task_progress_ratio,
)
from .dls_controller import DLSController
from .qp_controller import QPController

__all__ = [
    "ACTIVE_TOL",
    "BOX_VIOLATION_TOL",
    "PRESSED_TOL",
    "UNREACHABLE_RATIO",
    "DLSController",
    "LevelReport",
    "QPController",
    "StepResult",
    "StepStatus",
    "scale_into_box",
    "task_progress_ratio",
]
