"""Drive a MuJoCo-simulated arm with qpik's online cold start from a plain user loop.

The paper's arm as MJCF with a position servo per joint. Each control period the loop measures
the end effector, calls ``ColdStart.step``, writes the integrated joint position to the servos
and runs the physics. Headless; prints the sync time, the line deviation, the peak speed.
Run: ``python examples/mujoco_cold_start.py`` (``QPIK_EXAMPLE_QUICK=1``: shorter).
"""

import os

import mujoco
import numpy as np

import qpik
from qpik.motion import ColdStart, CommandKind, MotionPhase
from qpik.robots.mjcf import load_model
from qpik.trajectory import Ellipse, segment_distance

DT, SUBSTEPS, TOLERANCE = 1e-3, 4, 1e-4  # period [s], physics steps [1], sync threshold [m]
TRACKING = 0.1 if os.environ.get("QPIK_EXAMPLE_QUICK") else 0.5  # after the handover [s]


def main() -> None:
    arm = qpik.robots.paper_arm()  # |q̇| <= 1 rad/s, |q̈| <= 10 rad/s²
    model = load_model(arm, actuator="position", timestep=DT / SUBSTEPS, gravity=False)
    data = mujoco.MjData(model)
    ee = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
    q_cmd, v, a = np.full(arm.n, 0.5), np.zeros(arm.n), np.zeros(arm.n)  # rad, rad/s, rad/s²
    data.qpos[:] = q_cmd
    mujoco.mj_forward(model, data)
    ellipse = Ellipse([0.070, 0.030, 0.060], [0.020, 0.010], [1, 0, 0], [0, 1, 0], period=5.0)
    x_start, x_home = ellipse.position(0.0), data.site_xpos[ee].copy()  # [m]
    # ~5 ms servo lag: plan smoothed at j = 50 rad/s³; no jerk bound in the box (it destabilises)
    config = qpik.ControllerConfig(dt=DT, scale_weight=0.01, limits={"j_max": 50}, use_jerk=False)
    # without q it plans over its first cycles while the arm holds; times count from the move
    motion = ColdStart(qpik.QPController(arm, config), x_start, trajectory=ellipse, gain=50.0)
    deviation, peak_speed, sync, handover, k, plan = 0.0, 0.0, None, None, 0, 0
    while handover is None or k < handover + round(TRACKING / DT):
        x_meas = data.site_xpos[ee].copy()  # measured end effector [m]
        out = motion.step(q_cmd, v, x_measured=x_meas, a_prev=a)
        plan += out.kind is CommandKind.HOLD  # a planning cycle
        if handover is None and out.kind is not CommandKind.HOLD:
            deviation = max(deviation, float(segment_distance(x_meas[None], x_home, x_start)[0]))
            near = np.linalg.norm(x_start - x_meas) < TOLERANCE  # the last entry counts
            sync = ((k - plan) * DT if sync is None else sync) if near else None
            handover = None if out.phase is MotionPhase.COLD_START else k
        a, v = (out.v - v) / DT, out.v
        q_cmd = q_cmd + v * DT
        data.ctrl[:] = q_cmd  # position servos follow the integrated command
        mujoco.mj_step(model, data, nstep=SUBSTEPS)
        peak_speed = max(peak_speed, float(np.max(np.abs(data.qvel))))
        k += 1
    print(f"status: {motion.status.value}\nplanned duration: {motion.duration:.3f} s")
    print(f"planning: {plan} cycles\nhandover: {(handover - plan) * DT:.3f} s")
    print(f"sync time: {'none' if sync is None else f'{sync:.3f} s'}")
    print(f"line deviation: {deviation * 1e3:.4f} mm\npeak joint speed: {peak_speed:.4f} rad/s")


if __name__ == "__main__":
    main()
