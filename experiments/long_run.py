"""Soak test: 10⁶ steps of the closed loop with noise, random target switches and sensor dropouts.

The loop is :class:`qpik.sim.simulate.ClosedLoop`'s without its log (so that memory measures the
controller, plant and estimator, not the recording): each step ``k`` (``dt = 1 ms``)

1. measures ``x_meas = x(q_act) + N(0, σ² I)`` (σ = 0.5 mm); with probability
   ``DROPOUT_RATE`` the sample is NaN instead, and the estimate comes from the fusion
   estimator's model (``without_measurement()``), as in ``ClosedLoop.observe``;
2. commands ``u = K (x_d − x̂)`` (``K = 20 /s``) to qpik's QP controller (weighted, daqp,
   ``use_jerk = true``, null-space gain 300);
3. applies ``v`` to the kinematic plant (first-order lag ``T_d = 5 ms``).

The target ``x_d`` switches every 200–2000 steps (uniform) to a random point in the ball of
1.2× the arm's reach around its base: some are unreachable, some close to the base. Every step
is checked online (O(1) memory) against the joint limits — commanded velocity, acceleration,
jerk and position, actual position and velocity — with the rounding tolerances of
:func:`qpik.check_limits`; the commanded position integrated here is compared with the plant's
own integral (drift), and the estimate with the truth. Memory is sampled every
``steps / 50`` steps: ``tracemalloc`` (current Python allocations) and the resident set size
(``/proc/self/statm``); the growth is the least-squares slope over the second half [B/step].

``python -m experiments.long_run [--quick] --out DIR`` (full: 10⁶ steps; quick: 2·10⁴).
"""

from __future__ import annotations

import math
import os
import time
import tracemalloc
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qpik import ControllerConfig, QPController
from qpik.robots import BUILTIN
from qpik.sim.estimator import FusionEstimator
from qpik.sim.plant import KinematicPlant

from .common import exit_main, save_figure, write_json

DT = 1e-3  # [s]
GAIN = 20.0  # K [1/s]
NOISE = 5e-4  # σ [m]
LAG = 5e-3  # T_d [s]
DROPOUT_RATE = 1e-3  # share of sensor samples that are NaN [1]
SWITCH = (200, 2000)  # steps between target switches (uniform) [1]
FULL_STEPS, QUICK_STEPS = 1_000_000, 20_000
EPS = np.finfo(float).eps


@dataclass
class SoakResult:
    """What a soak run measured (SI units; memory in bytes)."""

    robot: str
    steps: int
    seed: int
    violations: dict[str, int]
    max_excess: dict[str, float]
    non_finite_commands: int
    statuses: dict[str, int]
    dropouts: int
    target_switches: int
    max_cmd_drift: float  # max |q_cmd (ours) − q_cmd (plant)| [rad]
    max_estimate_error: float  # max ‖x̂ − x_act‖ [m]
    memory_steps: list[int] = field(default_factory=list)
    tracemalloc_bytes: list[int] = field(default_factory=list)
    rss_bytes: list[int] = field(default_factory=list)
    tracemalloc_slope: float = math.nan  # [B/step], second half
    rss_slope: float = math.nan  # [B/step], second half
    wall_time_s: float = 0.0
    step_time_median_s: float = math.nan

    @property
    def total_violations(self) -> int:
        """Every sample over a limit, all quantities."""
        return int(sum(self.violations.values()))


def _rss_bytes() -> int:
    """Resident set size of this process [B] (Linux ``/proc/self/statm``; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def _slope(x: list[int], y: list[int]) -> float:
    """Least-squares slope of ``y`` over ``x`` on the second half of the samples."""
    half = len(x) // 2
    if len(x) - half < 2:
        return math.nan
    return float(np.polyfit(np.asarray(x[half:], float), np.asarray(y[half:], float), 1)[0])


def soak(
    steps: int,
    *,
    robot: str = "paper_arm",
    seed: int = 0,
    memory_samples: int = 50,
    trace_memory: bool = True,
) -> SoakResult:
    """Run the closed loop of the module doc for ``steps`` steps and return what it measured."""
    arm = BUILTIN[robot]()
    lim = arm.limits
    rng = np.random.default_rng(seed)
    cfg = ControllerConfig(damping=0.01, nullspace_gain=300.0, dt=DT, use_jerk=True)
    ctrl = QPController(arm, cfg)
    plant = KinematicPlant(arm, DT, lag=LAG, noise_std=NOISE)
    est = FusionEstimator(arm, DT, LAG, 0.5)
    q0 = np.clip(np.full(arm.n, 0.3), lim.q_min + 0.1, lim.q_max - 0.1)
    plant.reset(q0)
    est.reset(q0)
    base = arm.base[:3, 3]
    reach = float(sum(math.hypot(r.a, r.d) for r in arm.rows) + np.linalg.norm(arm.tool[:3, 3]))

    q_cmd, v_prev, a_prev = q0.copy(), np.zeros(arm.n), np.zeros(arm.n)
    q_act_prev = q0.copy()
    names = (
        "position_commanded",
        "velocity_commanded",
        "acceleration_commanded",
        "jerk_commanded",
        "position_actual",
        "velocity_actual",
    )
    viol = dict.fromkeys(names, 0)
    excess = dict.fromkeys(names, 0.0)
    statuses: Counter[str] = Counter()
    non_finite = dropouts = switches = 0
    max_drift = max_est = 0.0
    next_switch = 0
    target = base.copy()
    every = max(steps // memory_samples, 1)
    result = SoakResult(robot, steps, seed, viol, excess, 0, {}, 0, 0, 0.0, 0.0)
    times = np.empty(min(steps, 100_000))  # step wall times (the first 10⁵), for the median

    def over(name: str, amount: np.ndarray, tol: np.ndarray) -> None:
        bad = amount > tol
        if bad.any():
            viol[name] += int(np.count_nonzero(bad))
            excess[name] = max(excess[name], float(np.max(amount - tol)))

    if trace_memory:
        tracemalloc.start()
    t_start = time.perf_counter()
    for k in range(steps):
        if k == next_switch:
            d = rng.normal(size=3)
            target = base + d / np.linalg.norm(d) * reach * 1.2 * rng.uniform() ** (1 / 3)
            next_switch = k + int(rng.integers(SWITCH[0], SWITCH[1] + 1))
            switches += 1
        x_meas = plant.measure(rng)
        if rng.random() < DROPOUT_RATE:
            x_meas = np.full(3, np.nan)
        if np.all(np.isfinite(x_meas)):
            x_hat = est.correct(x_meas)
        else:
            dropouts += 1
            x_hat = est.without_measurement()
        max_est = max(max_est, float(np.linalg.norm(x_hat - plant.ee_position())))
        t0 = time.perf_counter()
        res = ctrl.step(q_cmd, v_prev, GAIN * (target - x_hat), a_prev=a_prev)
        if k < times.shape[0]:
            times[k] = time.perf_counter() - t0
        v = res.v
        statuses[res.status.value] += 1
        if not np.all(np.isfinite(v)):
            non_finite += 1
            v = np.zeros(arm.n)  # (never happens; counted, and the soak goes on)
        a = (v - v_prev) / DT
        qscale = max(1.0, float(np.max(np.abs(q_cmd))))
        over("velocity_commanded", np.abs(v) - lim.v_max, 1e-9 * lim.v_max + 16 * EPS * qscale / DT)
        over(
            "acceleration_commanded",
            np.abs(a) - lim.a_max,
            1e-9 * lim.a_max + 32 * EPS * qscale / DT**2,
        )
        if lim.j_max is not None:
            over(
                "jerk_commanded",
                np.abs(a - a_prev) / DT - lim.j_max,
                1e-9 * lim.j_max + 64 * EPS * qscale / DT**3,
            )
        plant.step(v)
        est.predict(v)
        q_cmd = q_cmd + v * DT
        q_act = plant.q
        tol_q = 1e-9 * np.maximum(np.abs(lim.q_min), np.abs(lim.q_max)) + 8 * EPS * qscale
        over("position_commanded", np.maximum(q_cmd - lim.q_max, lim.q_min - q_cmd), tol_q)
        over("position_actual", np.maximum(q_act - lim.q_max, lim.q_min - q_act), tol_q)
        v_act = (q_act - q_act_prev) / DT
        over(
            "velocity_actual", np.abs(v_act) - lim.v_max, 1e-9 * lim.v_max + 16 * EPS * qscale / DT
        )
        max_drift = max(max_drift, float(np.max(np.abs(q_cmd - plant.q_cmd))))
        v_prev, a_prev, q_act_prev = v, a, q_act
        if k % every == 0 or k == steps - 1:
            result.memory_steps.append(k)
            result.tracemalloc_bytes.append(
                tracemalloc.get_traced_memory()[0] if trace_memory else 0
            )
            result.rss_bytes.append(_rss_bytes())
    result.wall_time_s = time.perf_counter() - t_start
    if trace_memory:
        tracemalloc.stop()
    result.non_finite_commands = non_finite
    result.statuses = dict(statuses)
    result.dropouts = dropouts
    result.target_switches = switches
    result.max_cmd_drift = max_drift
    result.max_estimate_error = max_est
    result.tracemalloc_slope = _slope(result.memory_steps, result.tracemalloc_bytes)
    result.rss_slope = _slope(result.memory_steps, result.rss_bytes)
    result.step_time_median_s = float(np.median(times[: min(steps, times.shape[0])]))
    return result


def _figure(res: SoakResult, out: Path) -> str:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3))
    steps = np.asarray(res.memory_steps)
    ax.plot(steps, np.asarray(res.tracemalloc_bytes) / 1e6, label="tracemalloc (Python) [MB]")
    ax.plot(steps, (np.asarray(res.rss_bytes) - res.rss_bytes[0]) / 1e6, label="RSS − RSS₀ [MB]")
    ax.set_xlabel("step")
    ax.set_ylabel("MB")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"memory over {res.steps} closed-loop steps ({res.robot})", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, out, "long_run_memory")


def run(out_dir: str | Path, quick: bool = False, **_: Any) -> dict[str, Any]:
    """The soak of the module doc on the paper arm (10⁶ steps; quick: 2·10⁴)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = soak(QUICK_STEPS if quick else FULL_STEPS)
    data = asdict(res)
    data["total_violations"] = res.total_violations
    data["figures"] = [_figure(res, out)]
    mb = 1e6
    data["summary"] = [
        f"{res.steps} steps ({res.wall_time_s:.0f} s, median step "
        f"{res.step_time_median_s * 1e6:.0f} µs), "
        f"{res.target_switches} target switches, {res.dropouts} sensor dropouts",
        f"violations: {res.total_violations} ({res.violations}); non-finite commands: "
        f"{res.non_finite_commands}",
        f"drift |q_cmd − plant| ≤ {res.max_cmd_drift:.2e} rad; max ‖x̂ − x‖ = "
        f"{res.max_estimate_error * 1e3:.3f} mm",
        f"memory: tracemalloc {res.tracemalloc_bytes[0] / mb:.2f} → "
        f"{res.tracemalloc_bytes[-1] / mb:.2f} MB "
        f"(slope {res.tracemalloc_slope:.3g} B/step), RSS {res.rss_bytes[0] / mb:.1f} → "
        f"{res.rss_bytes[-1] / mb:.1f} MB (slope {res.rss_slope:.3g} B/step)",
        f"statuses: {res.statuses}",
    ]
    write_json(out / "long_run.json", data)
    return data


if __name__ == "__main__":
    exit_main(run, "long_run")
