"""``ruckig``: time-optimal jerk-limited joint motion to the IK solution, then tracking.

What an industrial user would pick instead of a cold start: Ruckig's offline trajectory from
``q_home`` (at rest) to the same in-limit IK solution ``q*`` as :mod:`.quintic` (the paper's
static DLS iterations with joint clamping, :func:`.common.start_solution`; at rest), under the
robot's velocity, acceleration and jerk limits (jerk unlimited if the robot has none), all joints
synchronised to arrive together (Ruckig's default). Sampled at ``dt`` as commanded positions;
then the common tracking phase. Needs the optional ``ruckig`` package
(``pip install 'qpik[ruckig]'``).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from qpik.errors import MissingDependencyError, SolverError
from qpik.sim.log import SimLog
from qpik.sim.simulate import Setup

from .common import run_joint_path, solution_info, start_solution, track_and_log


def _import_ruckig() -> Any:
    try:
        import ruckig
    except ImportError as exc:
        raise MissingDependencyError(
            "the ruckig baseline needs the ruckig package; install it with "
            "`pip install 'qpik[ruckig]'`"
        ) from exc
    return ruckig


def plan(q0: np.ndarray, q1: np.ndarray, limits: Any) -> Any:
    """Ruckig's time-optimal rest-to-rest trajectory ``q0 → q1`` under ``limits``."""
    rk = _import_ruckig()
    n = q0.shape[0]
    otg = rk.Ruckig(n)
    inp = rk.InputParameter(n)
    inp.current_position = q0.tolist()
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_position = q1.tolist()
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = limits.v_max.tolist()
    inp.max_acceleration = limits.a_max.tolist()
    inp.max_jerk = [float("inf")] * n if limits.j_max is None else limits.j_max.tolist()
    traj = rk.Trajectory(n)
    result = otg.calculate(inp, traj)
    if result not in (rk.Result.Working, rk.Result.Finished):
        raise SolverError(f"ruckig could not plan q_home -> q*: {result}")
    return traj


def run(setup: Setup, progress: Any = None) -> SimLog:
    """Ruckig to ``q*`` then tracking."""
    t0 = time.perf_counter()
    sol = start_solution(setup)
    traj = plan(setup.q_home, sol.q_star, setup.robot.limits)
    planning = time.perf_counter() - t0
    T = float(traj.duration)
    q_star = sol.q_star

    def sample(t: float) -> np.ndarray:
        if t >= T:
            return q_star.copy()
        return np.asarray(traj.at_time(t)[0], dtype=float)

    loop = setup.new_loop(progress)
    run_joint_path(loop, setup, sample, setup.steps(T))
    info = {**solution_info(sol), "duration": T}
    return track_and_log(
        loop, setup, method="ruckig", handover=loop.k, cold_start_time=planning, info=info
    )
