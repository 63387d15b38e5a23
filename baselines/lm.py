r"""``lm`` and ``lm_loop``: Levenberg–Marquardt IK for the current target, commanded directly.

The paper's "direct IK at t = 0". At every step the LM solver finds ``q_IK`` with
``x(q_IK) = x_d(t_{k+1})`` (warm-started at the current commanded position), from ``q_home``
with the full mismatch and the trajectory clock running from ``t = 0`` (no ramp, no cold start).

* ``lm`` — commanded directly: ``q_cmd,k+1 = q_IK``, i.e. ``v_k = (q_IK − q_cmd,k)/dt``. The first
  step carries the whole mismatch: a spike of ``|Δq|/dt`` (it scales with ``1/dt``).
* ``lm_loop`` — a first-order joint-space loop toward the IK solution,
  ``v_k = K_q (q_IK − q_cmd,k)`` with ``K_q`` = ``gain`` [1/s] (``K_q dt ≤ 1``): the spike is
  ``K_q |Δq|`` (it scales with the gain, not with ``dt``), and the loop lags the moving target
  by about ``|ẋ_d| / K_q``.

LM iteration (task dimension 3 < n, so the damped step is written in task space):
``Δq = Jᵀ (J Jᵀ + μ I)⁻¹ e``, accepted if it lowers ``‖e‖`` (then ``μ ← μ/10``), else
``μ ← 10 μ``; ``μ`` in m², starting at ``mu0``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from qpik.sim.log import Phase, SimLog
from qpik.sim.simulate import Setup

from .common import options


class LMOptions(BaseModel):
    """``[methods.lm]`` / ``[methods.lm_loop]``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    mu0: float = Field(1e-4, gt=0.0)  # initial LM damping μ [m²]
    tolerance: float = Field(1e-9, gt=0.0)  # IK residual [m]
    max_iterations: int = Field(100, ge=1)
    gain: float = Field(10.0, gt=0.0)  # K_q of lm_loop [1/s]


def lm_ik(
    robot: Any,
    x_target: np.ndarray,
    q0: np.ndarray,
    *,
    mu0: float = 1e-4,
    tolerance: float = 1e-9,
    max_iterations: int = 100,
) -> tuple[np.ndarray, float, int]:
    """Levenberg–Marquardt IK: ``(q, ‖e‖ [m], iterations)`` (module doc)."""
    q = np.asarray(q0, dtype=float).copy()
    x, jac = robot.position_and_jacobian(q)
    e = x_target - x
    err = float(np.linalg.norm(e))
    mu = mu0
    it = 0
    while err > tolerance and it < max_iterations:
        it += 1
        a = jac @ jac.T + mu * np.eye(3)
        q_try = q + jac.T @ np.linalg.solve(a, e)
        x_try, jac_try = robot.position_and_jacobian(q_try)
        e_try = x_target - x_try
        err_try = float(np.linalg.norm(e_try))
        if err_try < err:
            q, jac, e, err = q_try, jac_try, e_try, err_try
            mu = max(mu / 10.0, 1e-12)
        else:
            mu = min(mu * 10.0, 1e6)
    return q, err, it


def _run(setup: Setup, progress: Any, *, name: str, direct: bool) -> SimLog:
    opts = options(setup, name, LMOptions)
    loop = setup.new_loop(progress)
    traj = setup.trajectory
    dt = setup.dt
    alpha = 1.0 if direct else min(opts.gain * dt, 1.0)
    steps = setup.steps(setup.scenario.tracking.duration)
    residual = 0.0
    first_dq = None
    for k in range(steps):
        t0 = time.perf_counter()
        target = traj.position((k + 1) * dt)
        q_ik, err, _ = lm_ik(
            setup.robot,
            target,
            loop.q_cmd,
            mu0=opts.mu0,
            tolerance=opts.tolerance,
            max_iterations=opts.max_iterations,
        )
        v = alpha * (q_ik - loop.q_cmd) / dt
        elapsed = time.perf_counter() - t0
        if first_dq is None:
            first_dq = q_ik - loop.q_cmd
        residual = max(residual, err)
        loop.observe()
        loop.apply(
            v,
            x_ref=target,
            x_target=traj.position(k * dt),
            phase=Phase.TRACKING,
            status="lm" if err <= opts.tolerance else "lm_not_converged",
            compute_time=elapsed,
        )
    end = traj.position(steps * dt)
    assert first_dq is not None
    dq = float(np.max(np.abs(first_dq)))
    info = {
        "variant": "direct" if direct else "first-order loop",
        "gain": None if direct else opts.gain,
        "first_step_max_dq": dq,
        "predicted_spike": dq / dt if direct else opts.gain * dq,
        "max_ik_residual": residual,
    }
    return loop.build_log(
        method=name,
        x_home=setup.x_home,
        x_start=setup.x_start,
        handover_index=0,
        x_ref=end,
        x_target=end,
        phase=Phase.TRACKING,
        info=info,
        notes=("no cold start: tracks from q_home with the full mismatch",),
    )


def run(setup: Setup, progress: Any = None) -> SimLog:
    """``lm``: direct LM IK commanded each step."""
    return _run(setup, progress, name="lm", direct=True)


def run_loop(setup: Setup, progress: Any = None) -> SimLog:
    """``lm_loop``: first-order joint-space loop toward the LM IK solution."""
    return _run(setup, progress, name="lm_loop", direct=False)
