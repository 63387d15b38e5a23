"""Closed-form IK for many arms at once: ``qpik.batch`` on N configurations of one DH chain.

Each of N paper arms starts at ``q_home`` and is sent to its own reachable target (the tip
position of a random configuration). Every iteration is one batched damped least-squares step
``V = J_λ K (x* − x)`` for all arms (compiled over the arms with numba, else numpy), then
``Q ← Q + V dt``. Headless; prints the median and the largest final error over the arms.
Run: ``python examples/batch_ik.py`` (``QPIK_EXAMPLE_QUICK=1``: fewer arms and iterations).
"""

import os

import numpy as np

import qpik
from qpik.batch import batch_dls_step, batch_kinematics

QUICK = bool(os.environ.get("QPIK_EXAMPLE_QUICK"))
N = 200 if QUICK else 2000  # arms [1]
ITERATIONS = 300 if QUICK else 1000  # [1]
DT, GAIN, DAMPING = 1e-2, 10.0, 1e-3  # step [s], K [1/s], λ [m]


def main() -> None:
    arm = qpik.robots.paper_arm()
    rng = np.random.default_rng(0)
    # targets near home: random configurations within ±0.4 rad of q_home [rad]
    q_home = np.full(arm.n, 0.5)
    targets, _ = batch_kinematics(arm, q_home + rng.uniform(-0.4, 0.4, (N, arm.n)))  # (N, 3) m
    Q = np.tile(q_home, (N, 1))  # (N, n) [rad]
    for _ in range(ITERATIONS):
        X, _ = batch_kinematics(arm, Q)  # (N, 3) [m]
        V = batch_dls_step(arm, Q, GAIN * (targets - X), DAMPING)  # (N, n) [rad/s]
        Q = Q + V * DT
    errors = np.linalg.norm(targets - batch_kinematics(arm, Q)[0], axis=1)  # (N,) [m]
    print(f"arms: {N}")
    print(f"median final error: {np.median(errors) * 1e3:.6f} mm")
    print(f"max final error: {errors.max() * 1e3:.6f} mm")
    print(f"arms within 0.1 mm: {np.mean(errors < 1e-4) * 100:.1f} %")


if __name__ == "__main__":
    main()
