"""The online cold start from a plain loop on a kinematic (ideal, position-controlled) arm.

``qpik.motion.ColdStart`` moves the paper's arm from ``q_home`` along the straight line to the
start of an ellipse, time-optimally under the joint limits, hands over and tracks the ellipse.
One ``step`` call per control cycle; the loop owns the arm (here: integrate the command).
Headless; prints the status, the line deviation, the peak joint speed and acceleration over
their limits and the tracking error.
Run: ``python examples/cold_start_loop.py`` (``QPIK_EXAMPLE_QUICK=1``: a shorter run).
"""

import os

import numpy as np

import qpik
from qpik.motion import ColdStart, MotionPhase
from qpik.trajectory import Ellipse, segment_distance

DT = 1e-3  # control period [s]
TRACKING = 0.3 if os.environ.get("QPIK_EXAMPLE_QUICK") else 2.0  # tracking time [s]


def main() -> None:
    arm = qpik.robots.paper_arm()  # |q̇| <= 1 rad/s, |q̈| <= 10 rad/s², |q⃛| <= 1000 rad/s³
    ctrl = qpik.QPController(arm, qpik.ControllerConfig(dt=DT, use_jerk=True))
    ellipse = Ellipse([0.070, 0.030, 0.060], [0.020, 0.010], [1, 0, 0], [0, 1, 0], period=5.0)
    x_start = ellipse.position(0.0)  # [m]
    q, v, a = np.full(arm.n, 0.5), np.zeros(arm.n), np.zeros(arm.n)  # [rad], [rad/s], [rad/s²]
    x_home = arm.position(q)  # [m]
    motion = ColdStart(ctrl, x_start, trajectory=ellipse, q=q)  # plans before the loop
    deviation, peak_v, peak_a, errors, k = 0.0, 0.0, 0.0, [], 0
    while k * DT < motion.duration + TRACKING:
        out = motion.step(q, v, a_prev=a)
        a, v = (out.v - v) / DT, out.v
        q = q + v * DT
        x = arm.position(q)
        peak_v = max(peak_v, float(np.max(np.abs(v) / arm.limits.v_max)))
        peak_a = max(peak_a, float(np.max(np.abs(a) / arm.limits.a_max)))
        if out.phase is MotionPhase.COLD_START:
            deviation = max(deviation, float(segment_distance(x[None], x_home, x_start)[0]))
        else:
            errors.append(out.error)
        k += 1
    print(f"status: {motion.status.value}")
    print(f"planned duration: {motion.duration:.3f} s")
    print(f"line deviation: {deviation * 1e3:.5f} mm")
    print(f"peak speed / v_max: {peak_v:.4f}")
    print(f"peak acceleration / a_max: {peak_a:.4f}")
    print(f"final tracking error: {errors[-1] * 1e3:.4f} mm")


if __name__ == "__main__":
    main()
