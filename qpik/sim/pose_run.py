r"""The ``qpik`` method on a pose scenario (``[trajectory] kind = "pose_hold"``).

The online pose cold start (:class:`~qpik.motion.pose_motion.PoseColdStart`, built by
``ColdStart`` from the (4, 4) target) drives the scenario's plant from ``q_home`` to the held
pose, then holds it for ``tracking.duration``. Each step:

1. the position estimate ``p̂`` comes from the scenario's sensor and estimator
   (:meth:`~qpik.sim.loop.ClosedLoop.observe`); the orientation is the model's at the plant's
   actual joint position, ``R̂ = R(q_a)`` (an ideal orientation sensor: the plant has no
   orientation noise model);
2. ``motion.step(q_cmd, v_prev, X̂ = [R̂ p̂; 0 1], a_prev)``; its command is applied.

The log holds the position part (the metrics of ``docs/design.md`` §8: line deviation, sync
time, limits); the orientation is reported in the log's ``info``: ``final_orientation_error``
(the actual arm's ``‖rotvec(R* R(q_a)ᵀ)‖`` at the last sample [rad]) and
``max_orientation_error_tracking`` (its largest value from ``window_skip`` after the handover).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..motion import ColdStart, MotionPhase, PoseColdStart
from ..motion.pose import pose_of
from .log import Phase, SimLog


def orientation_errors(robot: Any, target: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``‖rotvec(R* R(q_k)ᵀ)‖`` [rad] of every row of ``q`` (N, n) against ``target`` (4, 4)."""
    rots = np.array([robot.pose(qk)[:3, :3] for qk in q])
    return np.linalg.norm(
        Rotation.from_matrix(target[:3, :3] @ rots.transpose(0, 2, 1)).as_rotvec(), axis=1
    )


def run_qpik_pose(setup: Any, progress: Any = None) -> SimLog:
    """The pose cold start and the hold of ``setup``'s pose scenario (module doc)."""
    from ..controller import QPController
    from ..motion.static import cold_start_info, motion_result

    sc = setup.scenario
    cs = sc.cold_start
    if cs.mode != "motion":
        raise ConfigError(
            f"cold_start.mode={cs.mode!r}: a pose scenario (trajectory.kind = 'pose_hold') runs "
            "the motion cold start only; use mode = 'motion'"
        )
    if cs.actuator_lag is not None:
        raise ConfigError(
            f"cold_start.actuator_lag={cs.actuator_lag!r}: the actuator model compensates "
            "position moves only; a pose scenario (trajectory.kind = 'pose_hold') runs without it"
        )
    target = sc.trajectory.pose()
    robot = setup.robot
    cfg = setup.controller.model_copy(update={"scale_weight": cs.scale_weight})
    motion = ColdStart.from_config(
        QPController(robot, cfg),
        target,
        cs,
        gain=setup.gain,
        ramp_time=sc.tracking.ramp_time,
        q=setup.q_home,  # planned before the loop starts, from the known home at rest
    )
    assert isinstance(motion, PoseColdStart)  # a (4, 4) start makes a pose cold start
    loop = setup.new_loop(progress)
    steps = setup.steps(sc.tracking.duration)
    t_wall = time.perf_counter()
    handover, errors, result = -1, [], None
    while True:
        x_hat = pose_of(robot.pose(loop.plant.q)[:3, :3], loop.observe())
        out = motion.step(loop.q_cmd, loop.v_prev, x_hat, a_prev=loop.a_prev)
        if result is None:
            errors.append(float(np.linalg.norm(target[:3, 3] - loop.plant.ee_position())))
            if out.phase is not MotionPhase.COLD_START:
                handover = loop.k
                result = motion_result(motion, errors, loop.q_cmd, time.perf_counter() - t_wall)
        if result is not None and loop.k - handover >= steps:
            break
        loop.apply(
            out.v,
            x_ref=out.reference[:3, 3],
            x_target=out.target[:3, 3],
            phase=Phase.COLD_START if result is None else Phase.TRACKING,
            status=out.step.status.value if out.step is not None else out.kind.value,
            scale=out.scale,
            compute_time=out.solve_time,
        )
    log = loop.build_log(
        method="qpik",
        x_home=setup.x_home,
        x_start=setup.x_start,
        handover_index=handover,
        x_ref=out.reference[:3, 3],
        x_target=out.target[:3, 3],
        phase=Phase.TRACKING,
        info=cold_start_info(result),
    )
    ang = orientation_errors(robot, target, log.q_act)
    window = log.t >= log.handover_time + sc.metrics.window_skip - 1e-12
    log.info.update(
        final_orientation_error=float(ang[-1]),
        handover_orientation_error=float(ang[handover]),
        max_orientation_error_tracking=float(ang[window].max()) if window.any() else float("nan"),
        orientation_tolerance=motion.orientation_tolerance,
    )
    return log
