r"""Whether a controller gets the compiled hot path, and which one.

:class:`~qpik.controller.QPController` and :class:`~qpik.controller.DLSController` ask
:func:`qp_hot_path` / :func:`dls_hot_path` for the compiled step of their configuration when the
kernels are available (the ``qpik[fast]`` extra): a :class:`~qpik.robots.DHChain` or a
:class:`~qpik.robots.TreeChain` (a URDF chain, :func:`~qpik.robots.from_urdf`), and for the
QP a solver fast path (``daqp``, ``proxqp``, ``osqp``; the strict priority: ``daqp``, through
``step_general`` only). The position task ``u`` (3,) runs :meth:`QPHotPath.step`; a pose
task's twist ``u`` (6,), user rows, a task weight, task scaling and the strict priority run
:meth:`QPHotPath.step_general` (:mod:`qpik.engine.general`). Everything else goes
through the general (numpy) path, which is also what runs without numba. The two run the same
formulas (:mod:`qpik.compiled`: the box, the QP, the progress ratio and the status are
each written once), the hot path only removes overhead; the tests compare them over random
states, bounds active or not.

The step itself (:mod:`qpik.engine.hot`):

1. **one kernel** fills preallocated buffers with ``x``, ``J``, ``w``, ``∇w``
   (:func:`qpik.compiled.kinematics.robot_kinematics`: the DH forward pass of
   :func:`qpik.compiled.dh_kernels.fk_jac_grad` or the tree's of
   :func:`qpik.compiled.tree_kernels.pose_jacobian`, then one ``∇w`` kernel for both), ``z = k
   ∇w``, the joint box (:func:`qpik.compiled.box.joint_box_kernel`), the progress ratio and the
   scaled QP (:mod:`qpik.compiled.qp_kernels`), after checking that every input is finite;
2. **the solver** on those buffers: for ``daqp`` its C routines from the same kernel
   (:mod:`qpik.compiled.daqp_direct`), else the solver adapters of :mod:`qpik.engine.adapters`;
3. **finishing** in the kernel: the solver's point is rejected if not finite or farther than
   ``BOX_VIOLATION_TOL`` outside the box, clipped into the box, the active joints and the status
   chosen as in the general path.

Whenever the hot path cannot answer (an input that is not a finite float64 vector of the right
shape, a solver failure, a replaced ``controller.solver``), its ``step`` returns ``None`` and
the general path runs the step from the start: its validation raises the usual errors and its
fallback (closed form scaled into the box) stays the one safety net.

``QPIK_HOTPATH=0`` in the environment (or :data:`ENABLED` set to ``False``) runs every step on
the general path; a kernel that does not compile (an untested numba) switches the hot path off
with a warning.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from typing import Any

from .compiled import daqp_direct
from .compiled.chain_arrays import DHArrays, TreeArrays
from .compiled.daqp_direct import DaqpDirect
from .compiled.jit import COMPILE_ERRORS
from .compiled.jit import HAVE_NUMBA as HAVE_NUMBA
from .engine.adapters import DaqpModel, Osqp, Proxqp
from .engine.hot import DLSHotPath, HotStepResult, QPHotPath
from .robots.chain import DHChain
from .robots.tree import TreeChain
from .solvers import ACCURATE_OPTIONS, DaqpSolver, OsqpSolver, ProxqpSolver

__all__ = [
    "ENABLED",
    "FAST_SOLVERS",
    "HAVE_NUMBA",
    "HotStepResult",
    "dls_hot_path",
    "qp_hot_path",
    "robot_arrays",
]

ENABLED: bool = os.environ.get("QPIK_HOTPATH", "1") != "0"
"""Set the environment variable ``QPIK_HOTPATH=0`` to run every step on the general path."""

FAST_SOLVERS = ("daqp", "proxqp", "osqp")
"""The solvers whose fast path the hot path takes over."""


def robot_arrays(robot: object) -> DHArrays | TreeArrays | None:
    """The packed kinematics of ``robot`` for the kernels: a :class:`~qpik.robots.DHChain`'s
    DH table or a :class:`~qpik.robots.TreeChain`'s fixed transforms and axes; ``None`` for any
    other robot (the general path runs its own kinematics)."""
    if isinstance(robot, DHChain):
        return DHArrays.from_chain(robot)
    if isinstance(robot, TreeChain):
        return TreeArrays.from_chain(robot)
    return None


def _usable(controller: Any) -> bool:
    if COMPILE_ERRORS and not _warned:
        _warn_compile_errors()
    return HAVE_NUMBA and ENABLED and not COMPILE_ERRORS


_warned = False


def _warn_compile_errors() -> None:
    global _warned
    _warned = True
    warnings.warn(
        "qpik's compiled hot path is off (the controllers use the numpy path): "
        + "; ".join(COMPILE_ERRORS),
        RuntimeWarning,
        stacklevel=3,
    )


def qp_hot_path(controller: Any) -> QPHotPath | None:
    """The hot path for ``controller`` (a QPController) if its configuration is the common one
    (module doc), else ``None``."""
    cfg = controller.config
    arrays = robot_arrays(controller.robot)
    if not _usable(controller) or not cfg.fast_path or arrays is None:
        return None
    if cfg.priority == "strict" and not isinstance(controller.solver, DaqpSolver):
        return None  # the strict form is compiled with daqp only
    general = controller.solver
    n = controller.n
    make: Callable[[QPHotPath], Any]
    if isinstance(general, DaqpSolver):
        direct = set(general.settings) <= set(DaqpDirect.SETTINGS_NAMES) and direct_verified()

        def make(hot: QPHotPath) -> Any:
            if direct:
                return DaqpDirect.on_workspace(hot.ws, general.settings)
            return DaqpModel(general, n)

    elif isinstance(general, ProxqpSolver):

        def make(hot: QPHotPath) -> Any:
            return Proxqp(general, n)

    elif isinstance(general, OsqpSolver):

        def make(hot: QPHotPath) -> Any:
            return Osqp(general, n, hot.px)

    else:
        return None
    return QPHotPath(controller, make, arrays)


def dls_hot_path(controller: Any) -> DLSHotPath | None:
    """The hot path for ``controller`` (a DLSController) on a DHChain or a TreeChain, else
    ``None``."""
    arrays = robot_arrays(controller.robot)
    if not _usable(controller) or arrays is None:
        return None
    return DLSHotPath(controller, arrays)


def direct_verified() -> bool:
    """Whether daqp's direct binding passed its self-check in this process
    with the controllers' daqp settings (:func:`qpik.compiled.daqp_direct.direct_verified`)."""
    return daqp_direct.direct_verified(ACCURATE_OPTIONS["daqp"])
