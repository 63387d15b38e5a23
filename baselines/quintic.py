r"""``quintic``: joint-space quintic from ``q_home`` to an IK solution of the start, then tracking.

IK solution: :func:`.common.start_solution`, the paper's static DLS iterations from ``q_home``
with *joint clamping* to the position limits (less a 0.01 rad margin), so ``q*`` is inside the
position limits (the paper's own ``q*`` is outside them for many home poses); see
:data:`.common.IK_SOLUTION`. Path, rest to rest with zero
acceleration at both ends: ``q(t) = q_home + (q* − q_home) s(t/T)``,
``s(u) = 10u³ − 15u⁴ + 6u⁵``. Duration: the shortest that keeps every joint within
``η`` = ``speed_fraction`` of its velocity, acceleration and jerk limits,

.. math::

    T = \max_i \max\!\Big(\tfrac{15}{8}\tfrac{|Δq_i|}{η v_i},\
    \sqrt{\tfrac{10}{\sqrt3}\tfrac{|Δq_i|}{η a_i}},\ \sqrt[3]{60\tfrac{|Δq_i|}{η j_i}}\Big).

The sampled commands are averages of the continuous profile, so they stay within the same
limits. Then the common tracking phase (QP tracker, ramped-in trajectory). The end effector
leaves the straight line in between: that is the point of this baseline (the paper's "Cartesian
wandering").
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from qpik.sim.log import SimLog
from qpik.sim.simulate import Setup
from qpik.trajectory import minimum_jerk, minimum_jerk_duration

from .common import options, run_joint_path, solution_info, start_solution, track_and_log


class QuinticOptions(BaseModel):
    """``[methods.quintic]``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    speed_fraction: float = Field(1.0, gt=0.0, le=1.0)  # η [1]


def quintic_duration(dq: np.ndarray, limits: Any, speed_fraction: float = 1.0) -> float:
    """Shortest quintic duration [s] for the joint displacement ``dq`` [rad] (module doc)."""
    eta = speed_fraction
    t = 0.0
    for i, d in enumerate(np.abs(dq)):
        if d == 0.0:
            continue
        j = None if limits.j_max is None else eta * float(limits.j_max[i])
        t = max(
            t,
            minimum_jerk_duration(
                float(d), eta * float(limits.v_max[i]), eta * float(limits.a_max[i]), j
            ),
        )
    return t


def run(setup: Setup, progress: Any = None) -> SimLog:
    """Quintic to ``q*`` then tracking."""
    opts = options(setup, "quintic", QuinticOptions)
    t0 = time.perf_counter()
    sol = start_solution(setup)
    dq = sol.q_star - setup.q_home
    T = max(quintic_duration(dq, setup.robot.limits, opts.speed_fraction), setup.dt)
    planning = time.perf_counter() - t0
    q_home = setup.q_home

    def sample(t: float) -> np.ndarray:
        return q_home + dq * minimum_jerk(t / T)[0]

    loop = setup.new_loop(progress)
    steps = setup.steps(T)
    run_joint_path(loop, setup, sample, steps)
    info = {**solution_info(sol), "duration": T, "speed_fraction": opts.speed_fraction}
    return track_and_log(
        loop, setup, method="quintic", handover=loop.k, cold_start_time=planning, info=info
    )
