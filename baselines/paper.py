"""``paper`` and ``paper_motion``: the paper's closed-form DLS cold start, as it describes it.

Both run the static cold start of :func:`qpik.cold_start.static_cold_start` (DLS + null space at
``t = 0``, ``[cold_start]`` static ``λ``, ``k``, ``ε``, 20 iterations), then track the trajectory
from ``q*`` with the paper's tracking controller: the closed-form DLS step (no joint bounds),
``u = ẋ_d + K (x_d − x̂)``, the trajectory clock starting at the handover at full speed (no
ramp), and ``λ``, ``k`` interpolated linearly from the static values to ``[controller]``'s over
``[cold_start] blend_time`` (the paper's §3.6).

* ``paper`` — exactly as the paper: the static iterations take no time, so the commanded
  position **jumps** from ``q_home`` to ``q*`` in one control step (logged honestly as the
  command ``(q* − q_home)/dt``; a real arm cannot do this).
* ``paper_motion`` — the same iterations executed as motion: iteration ``i`` is commanded as
  the constant velocity ``(q_{i+1} − q_i)/T_it`` for ``T_it`` = ``iteration_period``
  (default one control period), so the spike scales as ``1/T_it``.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from qpik.cold_start import static_cold_start
from qpik.controller import DLSController
from qpik.sim.log import Phase, SimLog
from qpik.sim.simulate import Setup

from .common import options, track_and_log


class PaperMotionOptions(BaseModel):
    """``[methods.paper_motion]``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    iteration_period: float | None = Field(None, gt=0.0)  # T_it [s]; None: one control period


def _iterates(setup: Setup) -> tuple[Any, list[np.ndarray]]:
    """The static cold start and its iterates ``q_0 = q_home, ..., q_m = q*``."""
    cs = setup.scenario.cold_start
    kw = {
        "damping": cs.static_damping,
        "nullspace_gain": cs.static_nullspace_gain,
        "tolerance": cs.tolerance,
    }
    result = static_cold_start(
        setup.robot, setup.q_home, setup.x_start, max_iterations=cs.max_iterations, **kw
    )
    assert result.q_history is not None
    return result, list(result.q_history)


def _blend(setup: Setup) -> Any:
    cs = setup.scenario.cold_start
    T = cs.blend_time
    lam0, k0 = cs.static_damping, cs.static_nullspace_gain
    lam1, k1 = setup.controller.damping, setup.controller.nullspace_gain
    if T <= 0.0:
        return None

    def blend(t: float) -> tuple[float | None, float | None]:
        if t >= T:
            return None, None
        h = t / T
        return lam0 + (lam1 - lam0) * h, k0 + (k1 - k0) * h

    return blend


def _run(setup: Setup, progress: Any, *, name: str, period: float | None) -> SimLog:
    result, qs = _iterates(setup)
    loop = setup.new_loop(progress)
    dt = setup.dt
    if period is None:  # teleport
        loop.observe()
        loop.apply(
            (result.q_star - setup.q_home) / dt,
            x_ref=setup.x_start,
            x_target=setup.x_start,
            phase=Phase.COLD_START,
            status="teleport",
        )
        notes = ("paper: q_cmd jumps from q_home to q* in one step at t = 0 (teleport)",)
    else:
        per = max(1, round(period / dt))
        for qa, qb in itertools.pairwise(qs):
            v = (qb - qa) / (per * dt)
            for _ in range(per):
                loop.observe()
                loop.apply(
                    v,
                    x_ref=setup.x_start,
                    x_target=setup.x_start,
                    phase=Phase.COLD_START,
                    status="iteration",
                )
        notes = (f"paper iterations executed one per {per * dt:.4g} s",)
    info = {
        "cold_start_status": result.status.value,
        "cold_start_iterations": result.iterations,
        "cold_start_final_error": result.final_error,
        "w_before": result.w_before,
        "w_after": result.w_after,
        "max_dq_per_iteration": float(np.max(np.abs(np.diff(np.array(qs), axis=0))))
        if len(qs) > 1
        else 0.0,
    }
    return track_and_log(
        loop,
        setup,
        method=name,
        handover=loop.k,
        cold_start_time=result.compute_time,
        info=info,
        notes=notes,
        controller=DLSController(setup.robot, setup.controller),
        trajectory=setup.trajectory,
        blend=_blend(setup),
    )


def run(setup: Setup, progress: Any = None) -> SimLog:
    """``paper``: static cold start, teleport, DLS tracking."""
    return _run(setup, progress, name="paper", period=None)


def run_motion(setup: Setup, progress: Any = None) -> SimLog:
    """``paper_motion``: the static iterations executed as motion, then DLS tracking."""
    opts = options(setup, "paper_motion", PaperMotionOptions)
    return _run(setup, progress, name="paper_motion", period=opts.iteration_period or setup.dt)
