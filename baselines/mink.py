"""``mink``: mink's differential IK driving toward the start point, then tracking.

The same arm as an MJCF model (:func:`qpik.robots.mjcf.load_model`, site ``ee``, joints
``joint1..N``). Each step ``mink.solve_ik`` solves a ``FrameTask`` on the site (position cost
1 /m, no orientation, task ``gain``) toward the trajectory's start under mink's
``ConfigurationLimit`` (joint ranges) and ``VelocityLimit`` (the robot's ``v_max``), with the
QP solver ``solver``; the returned velocity is the command. mink has no acceleration or jerk
limit, so the transition starts with a jump to the velocity limit. The transition ends when the
estimate ``x̂`` is within ``[cold_start] tolerance`` of the start (or at ``time_cap``); then
the common tracking phase. Needs the ``qpik[mink]`` extra (mink, mujoco).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from qpik.errors import MissingDependencyError
from qpik.robots.mjcf import joint_names, load_model
from qpik.sim.log import Phase, SimLog
from qpik.sim.simulate import Setup

from .common import options, track_and_log


class MinkOptions(BaseModel):
    """``[methods.mink]``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    gain: float = Field(1.0, gt=0.0, le=1.0)  # FrameTask gain [1] (mink's default)
    lm_damping: float = Field(0.0, ge=0.0)  # FrameTask Levenberg–Marquardt damping [1]
    damping: float = Field(1e-12, ge=0.0)  # solve_ik Tikhonov damping [1]
    solver: str = "daqp"


def _import_mink() -> Any:
    try:
        import mink
    except ImportError as exc:
        raise MissingDependencyError(
            "the mink baseline needs mink and mujoco; install them with `pip install 'qpik[mink]'`"
        ) from exc
    return mink


def run(setup: Setup, progress: Any = None) -> SimLog:
    """mink toward ``x_start``, then tracking."""
    opts = options(setup, "mink", MinkOptions)
    mink = _import_mink()
    robot = setup.robot
    t0 = time.perf_counter()
    model = load_model(robot)
    configuration = mink.Configuration(model)
    task = mink.FrameTask(
        "ee",
        "site",
        position_cost=1.0,
        orientation_cost=0.0,
        gain=opts.gain,
        lm_damping=opts.lm_damping,
    )
    task.set_target(mink.SE3.from_translation(setup.x_start))
    names = joint_names(robot)
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(
            model, {nm: float(v) for nm, v in zip(names, robot.limits.v_max, strict=True)}
        ),
    ]
    setup_time = time.perf_counter() - t0
    loop = setup.new_loop(progress)
    cs = setup.scenario.cold_start
    dt = setup.dt
    status = "time_capped"
    for _ in range(setup.steps(cs.time_cap)):
        x_hat = loop.observe()
        if np.linalg.norm(setup.x_start - x_hat) < cs.tolerance:
            status = "converged"
            break
        t1 = time.perf_counter()
        configuration.update(loop.q_cmd)
        v = np.asarray(
            mink.solve_ik(
                configuration, [task], dt, opts.solver, damping=opts.damping, limits=limits
            ),
            dtype=float,
        )
        elapsed = time.perf_counter() - t1
        loop.apply(
            v,
            x_ref=setup.x_start,
            x_target=setup.x_start,
            phase=Phase.COLD_START,
            status="mink",
            compute_time=elapsed,
        )
    info = {
        "transition_status": status,
        "task_gain": opts.gain,
        "solver": opts.solver,
        "limits": "ConfigurationLimit + VelocityLimit (no acceleration limit in mink)",
    }
    return track_and_log(
        loop, setup, method="mink", handover=loop.k, cold_start_time=setup_time, info=info
    )
