"""What the statuses promise beyond the weighted form with λ > 0.

* ``damping = 0``: the weighted minimiser is not unique; the controller defines the answer as
  the λ → 0 limit of the closed form, ``J⁺u + (I − J⁺J) z`` (no bound active), on every path,
  to the strict cascade's accuracy.
* Per-step overrides are validated on the compiled path too.
"""

from __future__ import annotations

import numpy as np
import pytest

from qpik import ControllerConfig, InvalidInputError, QPController, StepStatus, dls_step
from qpik.hierarchy import SLAB_WIDTH
from qpik.robots import panda, paper_arm
from qpik.solvers import available_solvers

SOLVERS = [
    s
    for s in ("daqp", "osqp", "proxqp", "quadprog", "clarabel", "piqp")
    if s in available_solvers()
]
ARMS = {"paper_arm": paper_arm, "panda": panda}


def _states(robot, rng: np.random.Generator, count: int):
    lim = robot.limits
    for _ in range(count):
        q = rng.uniform(np.maximum(lim.q_min, -2.0), np.minimum(lim.q_max, 2.0)) * 0.8
        u = rng.normal(size=3) * 0.02  # [m/s]: small, so that no bound is active
        z = rng.normal(size=robot.n) * 0.05  # [rad/s]
        yield q, u, z


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("arm", sorted(ARMS))
def test_zero_damping_is_the_minimum_norm_limit_of_the_closed_form(arm: str, solver: str) -> None:
    robot = ARMS[arm]()
    cfg = ControllerConfig(solver=solver, damping=0.0, dt=1e-3, strict_regularization=1e-7)
    ctrl = QPController(robot, cfg)
    checked = 0
    for q, u, z in _states(robot, np.random.default_rng(7), 12):
        jac = robot.jacobian(q)
        expected = np.linalg.pinv(jac) @ u + (np.eye(robot.n) - np.linalg.pinv(jac) @ jac) @ z
        np.testing.assert_allclose(dls_step(jac, u, 0.0, z), expected, atol=1e-9)
        # moving at ``expected`` already: the acceleration box |Δv| ≤ a_max dt is centred on it
        res = ctrl.step(q, expected, u, z)
        if res.status is StepStatus.OPTIMAL:
            # the strict cascade keeps a weak direction of the task within a slab of
            # qpik.hierarchy.SLAB_WIDTH = 1e-6 rad/s (hierarchy module doc), and its task stage is
            # regularised by strict_regularization (1e-7 m here: ~1e-10 relative): 2 slabs
            tol = 2.0 * SLAB_WIDTH
            np.testing.assert_allclose(res.v, expected, atol=tol)
            checked += 1
    assert checked >= 6  # most of these small commands leave every bound inactive


def test_overrides_are_validated_on_the_compiled_path() -> None:
    robot = paper_arm()
    ctrl = QPController(robot, ControllerConfig(dt=1e-3))
    q, v = np.full(5, 0.5), np.zeros(5)
    for bad in (True, float("nan"), -1.0, "0.01"):
        with pytest.raises(InvalidInputError, match="damping"):
            ctrl.step(q, v, np.zeros(3), damping=bad)
        with pytest.raises(InvalidInputError, match="nullspace_gain"):
            ctrl.step(q, v, np.zeros(3), nullspace_gain=bad)
