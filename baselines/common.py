"""Shared pieces of the baselines: option validation, the IK solution the joint-space baselines
move to, and a joint-space transition followed by the common QP tracking phase."""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from pydantic import BaseModel

from qpik.cold_start import ColdStartResult, ColdStartStatus, in_limit_ik
from qpik.config import validate_model
from qpik.sim.log import Phase, SimLog
from qpik.sim.simulate import ClosedLoop, Setup, track, tracking_reference


def options(setup: Setup, name: str, model: type[BaseModel]) -> Any:
    """Validate ``[methods.<name>]`` into ``model`` (``ConfigError`` naming the field)."""
    data: Mapping[str, Any] = setup.options(name)
    return validate_model(model, data, f"methods.{name}")


#: the in-limit IK solution keeps this far inside the position limits [rad]
IK_MARGIN = 0.01
#: iteration cap of the in-limit IK (the paper's 20 is often too few once joints are clamped)
IK_ITERATIONS = 200
#: the IK solution every joint-space baseline moves to (logged as ``info["ik_solution"]``)
IK_SOLUTION = (
    "limit-aware DLS from q_home: the paper's static iterations (DLS + null space, "
    "[cold_start] static λ, k) with joint clamping to [q_min + 0.01, q_max − 0.01] rad, "
    "up to 200 iterations; if they stall, the same from 0 and from q_home with the base "
    "turned by ±π (first converged wins)"
)


def start_solution(setup: Setup) -> ColdStartResult:
    """The IK solution of the trajectory start the joint-space baselines (quintic, ruckig) move
    to: :data:`IK_SOLUTION`, i.e. :func:`qpik.cold_start.limit_aware_ik` from ``q_home``.

    (:func:`qpik.cold_start.in_limit_ik`: further seeds only if the first run stalls.)
    Without clamping the iterates are exactly the paper's static cold start (same ``λ``,
    ``k``, ``ε``); with it, every iterate and so ``q*`` stays inside the position limits (the
    paper's unconstrained ``q*`` is outside them for many home poses, which would make these
    baselines violate the limits through no fault of their own). ``status`` is CONVERGED when
    ``‖e‖ < ε``, else ITERATION_CAPPED (the start is not reachable inside the limits from
    ``q_home`` by this local method).
    """
    t0 = time.perf_counter()
    cs = setup.scenario.cold_start
    robot = setup.robot
    q, err = in_limit_ik(
        robot,
        setup.x_start,
        setup.q_home,
        damping=cs.static_damping,
        nullspace_gain=cs.static_nullspace_gain,
        tolerance=cs.tolerance,
        max_iterations=IK_ITERATIONS,
        margin=IK_MARGIN,
    )
    it = 0
    status = ColdStartStatus.CONVERGED if err < cs.tolerance else ColdStartStatus.ITERATION_CAPPED
    lim = robot.limits
    inside = bool(np.all((q >= lim.q_min) & (q <= lim.q_max)))
    return ColdStartResult(
        "static",
        status,
        it,
        np.array([err]),
        q,
        robot.manipulability(setup.q_home),
        robot.manipulability(q),
        0.0,
        time.perf_counter() - t0,
        {"within_position_limits": inside},
    )


def run_joint_path(
    loop: ClosedLoop,
    setup: Setup,
    sample: Any,
    steps: int,
    *,
    status: str = "planned",
) -> None:
    """Command the joint path ``sample(t) -> q`` [rad] for ``steps`` steps.

    Each command is ``v_k = (q(t_{k+1}) − q(t_k)) / dt``, so the commanded position follows the
    sampled path exactly and the finite-difference metrics see the path's own derivatives.
    """
    dt = setup.dt
    q_prev = sample(0.0)
    for k in range(steps):
        t0 = time.perf_counter()
        q_next = sample((k + 1) * dt)
        v = (q_next - q_prev) / dt
        elapsed = time.perf_counter() - t0
        loop.observe()
        loop.apply(
            v,
            x_ref=setup.x_start,
            x_target=setup.x_start,
            phase=Phase.COLD_START,
            status=status,
            compute_time=elapsed,
        )
        q_prev = q_next


def track_and_log(
    loop: ClosedLoop,
    setup: Setup,
    *,
    method: str,
    handover: int,
    cold_start_time: float,
    info: dict[str, Any],
    notes: tuple[str, ...] = (),
    controller: Any = None,
    trajectory: Any = None,
    blend: Any = None,
) -> SimLog:
    """The common tracking phase (QP tracker, ramped-in trajectory by default) and the log."""
    from qpik.controller import QPController

    tracker = QPController(setup.robot, setup.controller) if controller is None else controller
    traj = tracking_reference(setup) if trajectory is None else trajectory
    k0 = loop.k
    track(
        loop,
        tracker,
        traj,
        setup.steps(setup.scenario.tracking.duration),
        gain=setup.gain,
        blend=blend,
    )
    end = traj.position((loop.k - k0) * setup.dt)
    return loop.build_log(
        method=method,
        x_home=setup.x_home,
        x_start=setup.x_start,
        handover_index=handover,
        x_ref=end,
        x_target=end,
        phase=Phase.TRACKING,
        cold_start_time=cold_start_time,
        info=info,
        notes=notes,
    )


def solution_info(sol: ColdStartResult) -> dict[str, Any]:
    """Facts about the IK solution for the log."""
    return {
        "ik_solution": IK_SOLUTION,
        "q_star_within_position_limits": sol.info["within_position_limits"],
        "q_star": np.round(sol.q_star, 6).tolist(),
        "ik_status": sol.status.value,
        "ik_error": sol.final_error,
    }
