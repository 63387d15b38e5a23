"""Shared pieces of the baselines: option validation, the IK solution they all move to, and a
joint-space transition followed by the common QP tracking phase."""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from pydantic import BaseModel

from qpik.cold_start import ColdStartResult, static_cold_start
from qpik.config import validate_model
from qpik.simlog import Phase, SimLog
from qpik.simulate import ClosedLoop, Setup, track, tracking_reference


def options(setup: Setup, name: str, model: type[BaseModel]) -> Any:
    """Validate ``[methods.<name>]`` into ``model`` (``ConfigError`` naming the field)."""
    data: Mapping[str, Any] = setup.options(name)
    return validate_model(model, data, f"methods.{name}")


def start_solution(setup: Setup) -> ColdStartResult:
    """The IK solution of the trajectory start every joint-space baseline moves to: the paper's
    static cold start ``q*`` from ``q_home`` (DLS + null space, ``[cold_start]`` settings)."""
    cs = setup.scenario.cold_start
    return static_cold_start(
        setup.robot,
        setup.q_home,
        setup.x_start,
        damping=cs.static_damping,
        nullspace_gain=cs.static_nullspace_gain,
        tolerance=cs.tolerance,
        max_iterations=cs.max_iterations,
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
        "ik_solution": "paper static cold start q* from q_home",
        "q_star": np.round(sol.q_star, 6).tolist(),
        "ik_status": sol.status.value,
        "ik_iterations": sol.iterations,
        "ik_error": sol.final_error,
    }
