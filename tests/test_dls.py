"""The closed-form reference and the identity behind the QP (docs/design.md §3–§4)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_q

from qpik import InvalidInputError, dls_step
from qpik.robots import BUILTIN


@pytest.mark.parametrize("arm", sorted(BUILTIN))
@pytest.mark.parametrize("damping", [1e-4, 1e-3, 1e-2, 1e-1])  # [m]
def test_dls_is_the_stacked_least_squares_solution(arm: str, damping: float) -> None:
    # v_dls minimises ‖Jv − u‖² + λ²‖v − z‖² = ‖[J; λI] v − [u; λz]‖²: solve that independently.
    robot = BUILTIN[arm]()
    rng = np.random.default_rng(11)
    for _ in range(10):
        J = robot.jacobian(random_q(robot, rng))
        u, z = rng.normal(size=3) * 0.1, rng.normal(size=robot.n)
        stacked = np.vstack([J, damping * np.eye(robot.n)])
        rhs = np.concatenate([u, damping * z])
        ref = np.linalg.lstsq(stacked, rhs, rcond=None)[0]
        v = dls_step(J, u, damping, z)
        # both are backward-stable solves of a problem with condition ~ ‖J‖/λ ≤ 1e4
        np.testing.assert_allclose(v, ref, rtol=0, atol=1e-9 * max(1.0, np.abs(ref).max()))


def test_damped_projector_form() -> None:
    # J_λ u + (I − J_λ J) z with J_λ = Jᵀ(JJᵀ + λ²I)⁻¹ written out literally.
    rng = np.random.default_rng(3)
    J = rng.normal(size=(3, 5)) * 0.05
    u, z, lam = rng.normal(size=3), rng.normal(size=5), 0.01
    j_lam = J.T @ np.linalg.inv(J @ J.T + lam**2 * np.eye(3))
    expected = j_lam @ u + (np.eye(5) - j_lam @ J) @ z
    np.testing.assert_allclose(dls_step(J, u, lam, z), expected, atol=1e-10)
    # the undamped projector gives a different answer: the damped one is not optional
    undamped = j_lam @ u + (np.eye(5) - np.linalg.pinv(J) @ J) @ z
    assert np.abs(undamped - expected).max() > 1e-6


def test_dls_rejects_bad_input() -> None:
    J = np.ones((3, 5))
    with pytest.raises(InvalidInputError, match="u must have shape"):
        dls_step(J, np.ones(2), 0.01)
    with pytest.raises(InvalidInputError, match="damping"):
        dls_step(J, np.ones(3), -1.0)
    with pytest.raises(InvalidInputError, match="z must be finite"):
        dls_step(J, np.ones(3), 0.01, np.array([np.nan, 0, 0, 0, 0]))
