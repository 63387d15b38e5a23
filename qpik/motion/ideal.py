"""The motion cold start driven on an ideal position-controlled arm (``q ← q + v dt``).

:func:`cold_start` runs either mode of :mod:`qpik.cold_start` from ``q_home``; :func:`run_motion`
drives a :class:`~qpik.motion.ColdStart` to its handover. A whole scenario with actuator lag
and sensor noise runs in :func:`qpik.sim.simulate.simulate`.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from .._validation import check_vector
from ..errors import InvalidInputError
from .config import ColdStartConfig
from .online import ColdStart
from .static import ColdStartResult, motion_result, static_cold_start
from .step import MotionPhase

if TYPE_CHECKING:  # pragma: no cover
    from ..config import ControllerConfig
    from ..robots import Robot

__all__ = ["cold_start", "run_motion"]


def cold_start(
    robot: Robot,
    q_home: object,
    x_start: object,
    *,
    mode: str = "motion",
    options: ColdStartConfig | None = None,
    controller_config: ControllerConfig | None = None,
    gain: float = 50.0,
) -> ColdStartResult:
    """Cold start from ``q_home`` [rad] to ``x_start`` [m] (module doc).

    ``static`` runs the paper's iterations. ``motion`` runs :class:`qpik.motion.ColdStart`
    (``options``' motion fields, feedback gain ``gain`` [1/s], the QP of ``controller_config``
    with ``options.scale_weight``) from rest at ``q_home`` on an ideal position-controlled arm,
    ``q_{k+1} = q_k + v_k dt``, measured by the model ``x(q_k)``, until the handover. The result
    carries the executed joint positions and commands (``q_history``, ``v_history``). Use
    :func:`qpik.sim.simulate.simulate` for a whole scenario with actuator lag and sensor noise.
    """
    opts = ColdStartConfig() if options is None else options
    if mode not in ("static", "motion"):
        raise InvalidInputError(f"mode must be 'static' or 'motion', got {mode!r}")
    q0 = robot.check_q(q_home, "q_home")
    xs = check_vector("x_start", x_start, 3)
    if mode == "static":
        return static_cold_start(
            robot,
            q0,
            xs,
            damping=opts.static_damping,
            nullspace_gain=opts.static_nullspace_gain,
            tolerance=opts.tolerance,
            max_iterations=opts.max_iterations,
        )
    from ..config import ControllerConfig
    from ..controller import QPController

    cfg = ControllerConfig() if controller_config is None else controller_config
    cfg = cfg.model_copy(update={"scale_weight": opts.scale_weight})
    t0 = time.perf_counter()
    motion = ColdStart.from_config(QPController(robot, cfg), xs, opts, gain=gain, q=q0)
    return run_motion(motion, q0, compute_start=t0)


def run_motion(motion: ColdStart, q_home: np.ndarray, *, compute_start: float) -> ColdStartResult:
    """Drive ``motion`` from rest at ``q_home`` with ``q ← q + v dt`` until its handover."""
    dt = motion.dt
    q = np.asarray(q_home, dtype=float).copy()
    v = np.zeros_like(q)
    a = np.zeros_like(q)
    qs, vs, errors = [q.copy()], [], []
    while True:
        out = motion.step(q, v, a_prev=a)
        errors.append(float(np.linalg.norm(motion.target - motion.robot.position(q))))
        if out.phase is not MotionPhase.COLD_START:
            break
        a = (out.v - v) / dt
        v = out.v
        q = q + v * dt
        qs.append(q.copy())
        vs.append(v.copy())
    n = q.shape[0]
    return motion_result(
        motion,
        errors,
        q,
        time.perf_counter() - compute_start,
        q_history=np.array(qs),
        v_history=np.array(vs).reshape(-1, n),
    )
