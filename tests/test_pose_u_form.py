"""The ``u`` form with a 6-row twist: the general path, the compiled path and the closed form agree.

``step(q, v_prev, u)`` with ``u`` (6,) is the pose task on ``J = [J_v; J_ω]``
(``robot.pose_jacobian``, world frame). The compiled path has taken it for a while; the general
path (its reference and fallback) must give the same step, so that a fallback never changes the
meaning of the input.
"""

from __future__ import annotations

import numpy as np
import pytest

from qpik.config import ControllerConfig
from qpik.controller import DLSController, QPController
from qpik.dls import dls_step
from qpik.errors import InvalidInputError
from qpik.robots import panda
from qpik.testing import general_path

ROBOT = panda()


def _general(make):  # type: ignore[no-untyped-def]
    with general_path():
        return make()


def _states(rng: np.random.Generator, count: int) -> list[tuple[np.ndarray, ...]]:
    lim = ROBOT.limits
    out = []
    for _ in range(count):
        q = rng.uniform(lim.q_min + 0.2, lim.q_max - 0.2)
        # at rest with a small twist (the box, a_max dt wide, does not bind) or moving with a
        # large one (it does)
        small = bool(rng.integers(2))
        v = np.zeros(ROBOT.n) if small else rng.uniform(-0.5, 0.5, ROBOT.n) * lim.v_max
        u = np.concatenate([rng.normal(size=3) * 0.2, rng.normal(size=3) * 0.5])
        u *= 1e-3 if small else 1.0
        out.append((q, v, u))
    return out


@pytest.mark.parametrize("priority", ["weighted", "strict"])
def test_general_path_takes_the_twist_and_equals_the_compiled_path(priority: str) -> None:
    cfg = ControllerConfig(priority=priority, dt=0.01)
    fast = QPController(ROBOT, cfg)
    slow = _general(lambda: QPController(ROBOT, cfg))
    assert fast.engine != "numpy" and slow.engine == "numpy"
    bound = 0
    for q, v, u in _states(np.random.default_rng(3), 40):
        a, b = fast.step(q, v, u), slow.step(q, v, u)
        assert a.status is b.status
        # daqp on both paths (the same QP): its solutions agree to its own accuracy
        np.testing.assert_allclose(a.v, b.v, atol=1e-9)
        assert b.box.contains(b.v)
        bound += int(b.active.any())
    assert 0 < bound < 40  # both sides of the box tested: some steps bound, some free


def test_twist_without_an_active_bound_is_the_pose_closed_form() -> None:
    """Weighted, no bound active: the QP's step is ``dls_step(J6, u, λ, z)``, and the closed-form
    controller gives the same ``dls_step`` (docs/design.md §4)."""
    cfg = ControllerConfig(dt=0.01)
    qp = _general(lambda: QPController(ROBOT, cfg))
    dls = DLSController(ROBOT, cfg)
    free = 0
    for q, v, u in _states(np.random.default_rng(4), 40):
        res = qp.step(q, v, u)
        J6 = ROBOT.pose_jacobian(q)
        z = cfg.nullspace_gain * ROBOT.manipulability_gradient(q)
        ref = dls_step(J6, u, cfg.damping, z)
        np.testing.assert_allclose(dls.step(q, v, u).v, ref, atol=1e-12)
        if not res.active.any():
            free += 1
            np.testing.assert_allclose(res.v, ref, atol=1e-6)
    assert free >= 10


def test_twist_form_checks_the_sizes_of_its_companions() -> None:
    ctrl = QPController(ROBOT, ControllerConfig())
    q, v = np.zeros(ROBOT.n), np.zeros(ROBOT.n)
    with pytest.raises(InvalidInputError, match="u_scalable"):
        ctrl.step(q, v, np.zeros(6), u_scalable=np.zeros(3))
    with pytest.raises(InvalidInputError, match="W"):
        ctrl.step(q, v, np.zeros(6), W=np.eye(3))
    with pytest.raises(InvalidInputError, match="u"):
        ctrl.step(q, v, np.zeros(4))
