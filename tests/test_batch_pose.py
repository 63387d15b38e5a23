"""The batched pose closed form (``qpik.batch.batch_pose_dls_step``) against ``qpik.dls.dls_step``
on each arm's own numpy pose Jacobian (``DHChain.pose_jacobian``), arm by arm."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_q

from qpik.batch import available_backends, batch_pose_dls_step
from qpik.compiled import batch_kernels
from qpik.dls import dls_step
from qpik.errors import InvalidInputError
from qpik.robots import BUILTIN, paper_arm

EPS = np.finfo(float).eps
DAMPING = 0.05  # λ [m]


def random_batch(chain, N: int, rng: np.random.Generator):  # type: ignore[no-untyped-def]
    """``Q`` (N, n) inside the limits [rad], twists ``U`` (N, 6) [m/s; rad/s], ``Z`` (N, n)."""
    Q = np.array([random_q(chain, rng) for _ in range(N)])
    return Q, rng.normal(scale=0.05, size=(N, 6)), rng.normal(scale=0.1, size=(N, chain.n))


@pytest.mark.parametrize("backend", available_backends())
def test_batched_pose_step_is_dls_step_per_arm(builtin_arm, backend: str) -> None:
    """Each row equals ``dls_step(J6, u, λ, z)`` to 1e-12 of its largest entry.

    Both sides solve the SPD system ``(J Jᵀ + λ² I) y = u − J z`` backward stably (Cholesky
    here, LU in numpy), so they differ by ~ε κ(J Jᵀ + λ² I) relative; with λ = 0.05 m
    ``κ ≤ (σ₁² + λ²) / λ² < 2000`` on these arms (checked below), i.e. ≤ 4.4e-13, and the
    kinematics differ by rounding (~1e-16 · reach per entry). Rows without ``z`` are checked too.
    """
    chain = builtin_arm
    rng = np.random.default_rng(21)
    Q, U, Z = random_batch(chain, 60, rng)
    V = batch_pose_dls_step(chain, Q, U, DAMPING, Z, backend=backend)
    V0 = batch_pose_dls_step(chain, Q, U, DAMPING, backend=backend)
    assert V.shape == V0.shape == Q.shape
    for i in range(Q.shape[0]):
        J = chain.pose_jacobian(Q[i])  # [J_v; J_ω], world frame (6, n)
        assert np.linalg.cond(J @ J.T + DAMPING**2 * np.eye(6)) < 2000
        for v, z in ((V[i], Z[i]), (V0[i], np.zeros(chain.n))):
            ref = dls_step(J, U[i], DAMPING, z)
            assert np.max(np.abs(v - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_batched_pose_step_achieves_the_twist_of_a_regular_pose() -> None:
    """With a tiny λ at a regular Panda configuration, ``J v = u`` to first order in λ²:
    ``J v − u = −λ² (J Jᵀ + λ² I)⁻¹ (u − J z)``, ≤ (λ/σ₆)² ‖u − J z‖ ≈ 1e-8 ‖u‖ here."""
    chain = BUILTIN["panda"]()
    q = np.array([0.1, -0.4, 0.2, -2.0, 0.1, 1.6, 0.5])  # [rad], away from singularities
    J = chain.pose_jacobian(q)
    s_min = np.linalg.svd(J, compute_uv=False)[-1]
    u = np.array([0.02, -0.01, 0.03, 0.1, -0.2, 0.05])  # [m/s; rad/s]
    lam = 1e-4 * s_min  # [m]
    for backend in available_backends():
        v = batch_pose_dls_step(chain, q[None], u[None], lam, backend=backend)[0]
        assert np.linalg.norm(J @ v - u) <= 2e-8 * np.linalg.norm(u)


def test_batched_pose_backends_agree_bitwise() -> None:
    """numpy and numba run the same kernel source (batch axis last vs ``prange``)."""
    if "numba" not in available_backends():
        pytest.skip("numba not installed: only one backend to compare")
    chain = BUILTIN["panda"]()
    Q, U, Z = random_batch(chain, 40, np.random.default_rng(22))
    np.testing.assert_array_equal(
        batch_pose_dls_step(chain, Q, U, 0.01, Z, backend="numpy"),
        batch_pose_dls_step(chain, Q, U, 0.01, Z, backend="numba"),
    )


def test_dls_rows_kernel_solves_the_normal_equations() -> None:
    """The m-row kernel for m = 1..6 against the normal equations ``(JᵀJ + λ²I) v = Jᵀu + λ²z``
    (docs/design.md §4) solved by numpy. A Gaussian (m, 7) ``J`` has ``σ₁ < √m + √7 + 1 ≈ 6``,
    so ``κ ≤ (σ₁² + λ²) / λ² ≈ 900`` for λ = 0.2: both solves agree to ~ε κ ≈ 2e-13 relative."""
    rng = np.random.default_rng(23)
    n, lam = 7, 0.2
    for m in range(1, 7):
        J, u, z = rng.normal(size=(m, n)), rng.normal(size=m), rng.normal(size=n)
        v, M, r = np.empty(n), np.empty((m, m)), np.empty(m)
        batch_kernels.dls_rows_kernel(J, u, lam, z, M, r, v)
        ref = np.linalg.solve(J.T @ J + lam**2 * np.eye(n), J.T @ u + lam**2 * z)
        assert np.max(np.abs(v - ref)) <= 1e-12 * np.max(np.abs(ref))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"U": np.zeros((4, 3))}, r"U must have shape \(4, 6\)"),
        ({"Z": np.zeros((3, 5))}, "Z must have shape"),
        ({"damping": 0.0}, r"damping must be finite and in \(0.0"),
        ({"U": np.full((4, 6), np.inf)}, "U must be finite"),
        ({"backend": "cuda"}, "backend must be one of"),
    ],
)
def test_batched_pose_validation(kwargs, match) -> None:  # type: ignore[no-untyped-def]
    args = {"Q": np.zeros((4, 5)), "U": np.zeros((4, 6)), "damping": 0.01, "Z": None}
    args.update(kwargs)
    backend = args.pop("backend", "auto")
    with pytest.raises(InvalidInputError, match=match):
        batch_pose_dls_step(paper_arm(), **args, backend=backend)
