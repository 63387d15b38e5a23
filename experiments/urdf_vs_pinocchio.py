"""URDF chains (``qpik.robots.from_urdf``) against pinocchio: pose and 6-D Jacobian errors.

For the example 7-DOF arm (tip ``tool``) and the Panda URDF of example-robot-data (tips
``panda_hand`` and ``panda_hand_tcp``), ``N`` seeded configurations uniform in the position limits:
the largest entry-wise difference of the tip pose (4, 4) [m, 1] and of the LOCAL_WORLD_ALIGNED
Jacobian (6, n) [m/rad, 1] from ``pinocchio.computeFrameJacobian``, for the compiled and the
plain kernels.

    python -m experiments.urdf_vs_pinocchio [--configs 1000]
"""

from __future__ import annotations

import argparse
from importlib import metadata, resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from qpik.robots import from_urdf

SEED = 20261215


def _panda_urdf() -> Path:
    files = metadata.files("example-robot-data") or []
    found = [f for f in files if str(f).endswith("panda_description/urdf/panda.urdf")]
    return Path(str(found[0].locate()))


def _errors(path: Path, tip: str, n_configs: int, compiled: bool) -> tuple[float, float]:
    robot = from_urdf(path, tip, a_max=10.0, compiled=compiled)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    fid = model.getFrameId(tip)
    idx = [model.joints[model.getJointId(name)] for name in robot.joint_names]
    rng = np.random.default_rng(SEED)
    worst_pose, worst_jac = 0.0, 0.0
    for _ in range(n_configs):
        q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
        qp = pin.neutral(model)
        qp[[j.idx_q for j in idx]] = q
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        jac = pin.computeFrameJacobian(model, data, qp, fid, pin.LOCAL_WORLD_ALIGNED)
        pose, jac6 = robot.pose_and_jacobian(q)
        worst_pose = max(worst_pose, float(np.abs(pose - data.oMf[fid].homogeneous).max()))
        worst_jac = max(worst_jac, float(np.abs(jac6 - jac[:, [j.idx_v for j in idx]]).max()))
    return worst_pose, worst_jac


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=1000, help="configurations per robot")
    args = parser.parse_args(argv)
    example = Path(str(resources.files("qpik") / "data" / "example_arm7.urdf"))
    cases = [(example, "tool"), (_panda_urdf(), "panda_hand"), (_panda_urdf(), "panda_hand_tcp")]
    print("| URDF | tip | kernels | max pose error | max Jacobian error |")
    print("|---|---|---|---|---|")
    for path, tip in cases:
        for compiled in (True, False):
            e_pose, e_jac = _errors(path, tip, args.configs, compiled)
            kind = "compiled" if compiled else "plain"
            print(f"| {path.name} | {tip} | {kind} | {e_pose:.2e} | {e_jac:.2e} |")


if __name__ == "__main__":
    main()
