"""Drive a MuJoCo-simulated arm with qpik's online cold start from a plain user loop.

The paper's 5-joint arm is exported to MJCF with one position servo per joint. Every control
period the loop reads the joint positions, measures the end effector, calls
``ColdStart.step`` and writes the integrated joint position to the servos, then runs MuJoCo.
Headless; prints the synchronisation time, the deviation from the straight line, the peak
joint speed and the median wall time of one ``step`` call.
Run: ``python examples/mujoco_cold_start.py``.
"""

from __future__ import annotations

import mujoco
import numpy as np

import qpik
from qpik.motion import ColdStart, CommandKind, MotionPhase
from qpik.robots.mjcf import load_model
from qpik.trajectory import Ellipse, segment_distance

DT = 1e-3  # control period [s]
SUBSTEPS = 4  # physics steps per control period [1]
TOLERANCE = 1e-4  # synchronisation threshold [m]
TRACKING = 0.5  # tracking after the handover [s]


def main() -> None:
    arm = qpik.robots.paper_arm()  # |q̇| <= 1 rad/s, |q̈| <= 10 rad/s²
    model = load_model(arm, actuator="position", timestep=DT / SUBSTEPS, gravity=False)
    data = mujoco.MjData(model)
    ee = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
    q_home = np.full(arm.n, 0.5)  # [rad]
    data.qpos[:] = q_home
    mujoco.mj_forward(model, data)

    ellipse = Ellipse([0.070, 0.030, 0.060], [0.020, 0.010], [1, 0, 0], [0, 1, 0], period=5.0)
    x_start = ellipse.position(0.0)  # [m]
    x_home = data.site_xpos[ee].copy()
    # the servos lag the command by ~5 ms: the move is planned time-optimally at the limits,
    # and a lower jerk limit (50 rad/s³, not the arm's 1000) keeps the lagging arm within 0.1 mm
    # of the straight line (a user who wants a margin lowers the limits)
    config = qpik.ControllerConfig(dt=DT, scale_weight=0.01, limits={"j_max": 50.0})
    controller = qpik.QPController(arm, config)
    # built without q: the move is planned over the first cycles (a bounded piece of work per
    # cycle, status "planning") while the arm holds; the times below count from the move's start
    motion = ColdStart(controller, x_start, trajectory=ellipse, gain=50.0)

    q_cmd, v, a = q_home.copy(), np.zeros(arm.n), np.zeros(arm.n)
    deviation, peak_speed, sync, handover, k = 0.0, 0.0, None, None, 0
    cycle_times: dict[bool, list[float]] = {True: [], False: []}  # [s], by "moving"
    plan_cycles, plan_worst = 0, 0.0  # planning cycles, their longest step() [s]
    while handover is None or k < handover + round(TRACKING / DT):
        x_meas = data.site_xpos[ee].copy()  # measured end effector [m]
        out = motion.step(q_cmd, v, x_measured=x_meas, a_prev=a)
        if out.kind is CommandKind.HOLD:
            plan_cycles, plan_worst = plan_cycles + 1, max(plan_worst, out.solve_time)
        elif handover is None:
            deviation = max(deviation, float(segment_distance(x_meas[None], x_home, x_start)[0]))
            far = np.linalg.norm(x_start - x_meas) >= TOLERANCE
            sync = None if far else ((k - plan_cycles) * DT if sync is None else sync)
            if out.phase is not MotionPhase.COLD_START:
                handover = k
        if out.kind is not CommandKind.HOLD:
            cycle_times[handover is None].append(out.solve_time)
        a, v = (out.v - v) / DT, out.v
        q_cmd = q_cmd + v * DT
        data.ctrl[:] = q_cmd  # position servos follow the integrated command
        for _ in range(SUBSTEPS):
            mujoco.mj_step(model, data)
        peak_speed = max(peak_speed, float(np.max(np.abs(data.qvel))))
        k += 1

    assert handover is not None
    print(f"status: {motion.status.value}")
    print(f"planned duration: {motion.duration:.3f} s")
    print(f"planning: {plan_cycles} cycles, longest {plan_worst * 1e3:.3f} ms")
    print(f"handover: {(handover - plan_cycles) * DT:.3f} s")
    print(f"sync time: {'none' if sync is None else f'{sync:.3f} s'}")
    print(f"line deviation: {deviation * 1e3:.4f} mm")
    print(f"peak joint speed: {peak_speed:.4f} rad/s")
    move, track = (1e6 * np.median(cycle_times[m]) for m in (True, False))
    print(f"median cycle time: {move:.0f} µs moving, {track:.0f} µs tracking")


if __name__ == "__main__":
    main()
