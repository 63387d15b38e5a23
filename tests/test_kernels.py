"""Compiled kernels (qpik.compiled.dh_kernels, qpik.compiled.kinematics) and the batched step
(qpik.batch) against references.

References: ``DHChain.kinematics`` (numpy, SVD/trace form) for ``x, J, w, ∇w``; the normal
equations of docs/design.md §4, ``(JᵀJ + λ²I) v = Jᵀu + λ²z``, solved by ``np.linalg.solve``
for the DLS step; central differences of the compiled ``w`` for ``∇w``; per-arm loops for the batch.
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from conftest import BUILTIN_ARMS, central_difference, offset_chain, random_q, reach

import qpik
from qpik import batch
from qpik.batch import available_backends, batch_dls_step, batch_kinematics
from qpik.compiled import chain_arrays, dh_kernels, kinematics
from qpik.errors import InvalidInputError, MissingDependencyError
from qpik.robots import BUILTIN, CONVENTIONS, DHChain, JointLimits, paper_arm

EPS = np.finfo(float).eps
N_STATES = 100  # random configurations per arm


def kappa(J: np.ndarray) -> float:
    """Condition number ``σ1/σ3`` of a (3, n) Jacobian."""
    s = np.linalg.svd(J, compute_uv=False)
    return float(s[0] / s[-1])


def normal_equations_step(J, u, damping, z):
    """DLS step from ``(JᵀJ + λ²I) v = Jᵀu + λ²z`` (docs/design.md §4), independent of the
    kernel."""
    n = J.shape[1]
    return np.linalg.solve(J.T @ J + damping**2 * np.eye(n), J.T @ u + damping**2 * z)


def planar_2r() -> DHChain:
    """Two joints: J (3, 2) has rank ≤ 2 < 3, so ``w = sqrt(det(J Jᵀ)) = 0`` identically."""
    limits = JointLimits.create(2, -np.pi, np.pi, 1.0, 10.0)
    return DHChain([(0.0, 0.3, 0.0), (0.0, 0.2, 0.0)], limits, name="planar_2r")


# ------------------------------------------------------------------------------ per-arm kernels
@pytest.fixture(params=[*BUILTIN_ARMS, *CONVENTIONS])
def any_chain(request: pytest.FixtureRequest) -> DHChain:
    """The built-in arms, and :func:`offset_chain` (offsets, base, tool) in both conventions."""
    if request.param in CONVENTIONS:
        return offset_chain(request.param)
    return BUILTIN[request.param]()


def test_compiled_matches_numpy_kinematics(any_chain):
    """x, J, w, ∇w equal ``DHChain.kinematics`` on paper_arm, ur5, panda and both DH conventions.

    Tolerances: ``x``, ``J`` to ``1e-13 · reach`` (same products, other order: ~ε · reach).
    ``w`` and ``∇w`` (relative to ``max|∇w|``) to ``1e-13 + 4 ε κ²``: the numpy path forms
    ``det(J Jᵀ)`` and solves with ``J Jᵀ`` (condition κ², κ = σ1/σ3), so its rounding error is a
    small multiple of ``ε κ²``; the kernel's pivoted Gram–Schmidt errs by ~ε κ.
    """
    rng = np.random.default_rng(8)
    chain = any_chain
    kin = chain_arrays.CompiledKinematics(chain)
    atol = 1e-13 * reach(chain)  # [m]
    for _ in range(N_STATES):
        q = random_q(chain, rng)
        x, J, w, grad = kin.update(q)
        x_ref, J_ref, w_ref, grad_ref = chain.kinematics(q)
        rtol = 1e-13 + 4 * EPS * kappa(J_ref) ** 2
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=atol)
        np.testing.assert_allclose(J, J_ref, rtol=0, atol=atol)
        assert abs(w - w_ref) <= rtol * w_ref
        assert np.max(np.abs(grad - grad_ref)) <= rtol * np.max(np.abs(grad_ref))


def test_gradient_matches_finite_differences(builtin_arm):
    """∇w against central differences of the compiled ``w`` (h = 1e-5 rad).

    Error of the difference ~ h²/6 |w'''| + ε |w| / h, both ≲ 1e-10 |w| here; tolerance 1e-7
    of ``max|∇w|`` leaves room for the larger third derivatives of near-singular draws.
    """
    rng = np.random.default_rng(9)
    kin = chain_arrays.CompiledKinematics(builtin_arm)
    for _ in range(10):
        q = random_q(builtin_arm, rng, margin=1e-3)
        grad = kin.update(q)[3].copy()
        fd = central_difference(lambda p: kin.update(p)[2], q, 1e-5)
        assert np.max(np.abs(grad - fd)) <= 1e-7 * np.max(np.abs(grad))


def test_near_singular_agrees_with_numpy():
    """Approaching the stretched paper arm (q ~ 1e-6 rad), w and ∇w stay continuous.

    κ ~ 1e6 there; both paths err by ~ε κ ≈ 1e-10 relative (the numpy path switches to its SVD
    form); tolerance 1e-7.
    """
    chain = paper_arm()
    kin = chain_arrays.CompiledKinematics(chain)
    rng = np.random.default_rng(10)
    for _ in range(10):
        q = 1e-6 * rng.normal(size=chain.n)
        _, _, w, grad = kin.update(q)
        _, _, w_ref, grad_ref = chain.kinematics(q)
        assert abs(w - w_ref) <= 1e-7 * w_ref
        assert np.max(np.abs(grad - grad_ref)) <= 1e-7 * np.max(np.abs(grad_ref))


def test_stretched_pose_gives_an_ascent_subgradient():
    """At the stretched paper arm (rank 2, w = 0) ∇w is finite, nonzero, and raises w.

    ``w`` is a cone there, ``w(q0 + δ) ≈ σ1σ2 ‖B δ‖``, and ``∇w = σ1σ2 Bᵀq3`` (``q3`` a unit null
    vector of ``J``) satisfies ``w(q0 + h ĝ) ≥ h ‖∇w‖`` to first order (Cauchy–Schwarz). h = 1e-6
    rad; second-order terms are ~h relative, so the factor 1 - 1e-3 is a wide margin.
    """
    chain = paper_arm()
    kin = chain_arrays.CompiledKinematics(chain)
    q0 = np.zeros(chain.n)
    x, J, w, grad = (np.copy(v) for v in kin.update(q0))
    x_ref, J_ref, _, _ = chain.kinematics(q0)
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-15)
    np.testing.assert_allclose(J, J_ref, rtol=0, atol=1e-15)
    assert w == 0.0
    assert np.all(np.isfinite(grad))
    norm = np.linalg.norm(grad)
    assert norm > 1e-4  # [m³/rad], ~σ1σ2 |H| for this arm
    h = 1e-6  # [rad]
    assert kin.update(q0 + h * grad / norm)[2] >= (1 - 1e-3) * h * norm


def test_fewer_than_three_joints_gives_zero_manipulability():
    """n = 2: J Jᵀ (3x3) is singular everywhere, so w = 0 and ∇w = 0 exactly (as numpy)."""
    chain = planar_2r()
    kin = chain_arrays.CompiledKinematics(chain)
    _, _, w, grad = kin.update(np.array([0.3, -0.7]))
    assert w == 0.0
    np.testing.assert_array_equal(grad, 0.0)
    assert chain.kinematics(np.array([0.3, -0.7]))[2] == 0.0


def test_update_returns_views_and_validates():
    chain = paper_arm()
    kin = chain_arrays.CompiledKinematics(chain)
    x, J, _, grad = kin.update(np.full(5, 0.5))
    assert x is kin.x and J is kin.J and grad is kin.grad
    J_first = J.copy()
    kin.update(np.zeros(5))
    np.testing.assert_array_equal(kin.update([0.5] * 5)[1], J_first)  # lists go via check_q
    np.testing.assert_array_equal(kin.update(np.full(10, 0.5)[::2])[1], J_first)  # strided
    for bad in (np.zeros(4), np.zeros((5, 1)), np.array([0, 0, np.nan, 0, 0.0])):
        with pytest.raises(InvalidInputError, match="q must"):
            kin.update(bad)
    assert kin.warmup() >= 0.0


# ------------------------------------------------------------------------------ DLS kernel
@pytest.mark.parametrize("n", [3, 5, 7])
def test_dls_kernel_matches_normal_equations(n):
    """v = J_λ u + (I − J_λ J) z equals the normal-equation solution to 1e-10 of max|v|.

    Random J (entries ~0.1 m/rad), λ from 1e-3 to 0.1 m: κ(JᵀJ + λ²I) ≤ ~1e5, so both solves err
    by ≲ 1e-11.
    """
    rng = np.random.default_rng(n)
    for damping in (1e-3, 1e-2, 1e-1):  # [m]
        J = 0.1 * rng.normal(size=(3, n))
        u, z = rng.normal(size=3), rng.normal(size=n)  # [m/s], [rad/s]
        v = np.empty(n)
        dh_kernels.dls_kernel(J, u, damping, z, v)
        ref = normal_equations_step(J, u, damping, z)
        assert np.max(np.abs(v - ref)) <= 1e-10 * np.max(np.abs(ref))
        dh_kernels.dls_kernel(J, u, damping, z, z)  # v_out may alias z
        np.testing.assert_array_equal(z, v)


def test_dls_kernel_at_singular_jacobian_is_finite():
    chain = paper_arm()
    J = chain.jacobian(np.zeros(chain.n))  # rank 2
    u, z, v = np.array([0.01, 0.0, 0.0]), np.zeros(chain.n), np.empty(chain.n)
    dh_kernels.dls_kernel(J, u, 0.01, z, v)
    ref = normal_equations_step(J, u, 0.01, z)
    assert np.all(np.isfinite(v))
    assert np.max(np.abs(v - ref)) <= 1e-10 * np.max(np.abs(ref))


# ------------------------------------------------------------------------------ fallback
def test_plain_python_kernels_are_identical(builtin_arm):
    """The un-jitted kernels (``.py_func`` and the fully plain namespace) give bitwise the same
    results: same operations in the same order, no fastmath.
    """
    rng = np.random.default_rng(11)
    chain = builtin_arm
    kin = chain_arrays.CompiledKinematics(chain)
    plain = kinematics.plain_kernels()
    n = chain.n
    for _ in range(5):
        q = random_q(chain, rng)
        x, J, w, grad = (np.copy(v) for v in kin.update(q))
        buf = np.zeros_like(kin._buf)
        assert plain.fk_jac_grad_packed(q, kin._params, buf) == w
        x2, J2, grad2, *_ = plain.unpack_buffer(buf, n)
        for got, want in ((x2, x), (J2, J), (grad2, grad)):
            np.testing.assert_array_equal(got, want)
        out = [np.empty(3), np.empty((3, n)), np.empty(n)]
        work = [np.empty((n, 3)), np.empty((n, 3)), np.empty((3, n)), np.empty((3, 3))]
        assert dh_kernels.fk_jac_grad.py_func(q, *kin.dh.args, *out, *work) == w
        u, z = rng.normal(size=3), rng.normal(size=n)
        v, v_py = np.empty(n), np.empty(n)
        dh_kernels.dls_kernel(J, u, 0.02, z, v)
        dh_kernels.dls_kernel.py_func(J, u, 0.02, z, v_py)
        np.testing.assert_array_equal(v_py, v)


def test_module_imports_and_works_without_numba(monkeypatch):
    """With numba unimportable the module loads, HAVE_NUMBA is False, results are unchanged, and
    the batch module offers only the numpy backend, naming the extra for the other.
    """
    monkeypatch.setitem(sys.modules, "numba", None)  # makes `import numba` raise ImportError
    name = "qpik.compiled.dh_kernels_nonumba"
    spec = importlib.util.spec_from_file_location(name, dh_kernels.__file__)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)  # dataclasses look the module up
    spec.loader.exec_module(module)
    assert module.HAVE_NUMBA is False
    assert module.fk_jac_grad.py_func is module.fk_jac_grad
    # the packed layer, loaded over the plain kernels (its `from . import dh_kernels`)
    monkeypatch.setattr(qpik.compiled, "dh_kernels", module)
    monkeypatch.setitem(sys.modules, "qpik.compiled.dh_kernels", module)
    kin_spec = importlib.util.spec_from_file_location(
        "qpik.compiled.kinematics_nonumba", kinematics.__file__
    )
    kin_module = importlib.util.module_from_spec(kin_spec)
    monkeypatch.setitem(sys.modules, kin_spec.name, kin_module)
    kin_spec.loader.exec_module(kin_module)
    # its Python side over those kernels (its `from .kinematics import`)
    monkeypatch.setitem(sys.modules, "qpik.compiled.kinematics", kin_module)
    arr_spec = importlib.util.spec_from_file_location(
        "qpik.compiled.chain_arrays_nonumba", chain_arrays.__file__
    )
    arr_module = importlib.util.module_from_spec(arr_spec)
    monkeypatch.setitem(sys.modules, arr_spec.name, arr_module)
    arr_spec.loader.exec_module(arr_module)
    assert arr_module.HAVE_NUMBA is False
    chain = paper_arm()
    q = np.full(chain.n, 0.4)
    got = arr_module.CompiledKinematics(chain).update(q)
    want = chain_arrays.CompiledKinematics(chain).update(q)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)
    monkeypatch.setattr(batch, "dh_kernels", module)
    assert available_backends() == ("numpy",)
    Q = np.full((2, chain.n), 0.4)
    np.testing.assert_array_equal(batch_kinematics(chain, Q)[1][0], want[1])
    with pytest.raises(MissingDependencyError, match=r"qpik\[fast\]"):
        batch_kinematics(chain, Q, backend="numba")


# ------------------------------------------------------------------------------ batch
@pytest.mark.parametrize("backend", available_backends())
def test_batch_matches_per_arm_loop(builtin_arm, backend):
    """Batch x, J and DLS steps equal the per-arm references (same tolerances as above)."""
    chain = builtin_arm
    rng = np.random.default_rng(12)
    N, n, damping = 25, chain.n, 0.02  # damping [m]
    Q = np.array([random_q(chain, rng) for _ in range(N)])
    U, Z = rng.normal(size=(N, 3)), rng.normal(size=(N, n))
    X, J = batch_kinematics(chain, Q, backend=backend)
    V = batch_dls_step(chain, Q, U, damping, Z, backend=backend)
    V0 = batch_dls_step(chain, Q, U, damping, backend=backend)
    assert X.shape == (N, 3) and J.shape == (N, 3, n) and V.shape == (N, n)
    atol = 1e-13 * reach(chain)
    for i in range(N):
        x_ref, J_ref = chain.position_and_jacobian(Q[i])
        np.testing.assert_allclose(X[i], x_ref, rtol=0, atol=atol)
        np.testing.assert_allclose(J[i], J_ref, rtol=0, atol=atol)
        for v, z in ((V[i], Z[i]), (V0[i], np.zeros(n))):
            ref = normal_equations_step(J_ref, U[i], damping, z)
            assert np.max(np.abs(v - ref)) <= 1e-10 * np.max(np.abs(ref))


def test_batch_backends_agree_bitwise():
    """numpy and numba backends run the same kernel source: identical results."""
    if "numba" not in available_backends():
        pytest.skip("numba not installed: only one backend to compare")
    chain = paper_arm()
    rng = np.random.default_rng(13)
    Q, U = rng.uniform(-2, 2, (30, chain.n)), rng.normal(size=(30, 3))
    for a, b in zip(
        batch_kinematics(chain, Q, backend="numpy"),
        batch_kinematics(chain, Q, backend="numba"),
        strict=True,
    ):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(
        batch_dls_step(chain, Q, U, 0.01, backend="numpy"),
        batch_dls_step(chain, Q, U, 0.01, backend="numba"),
    )


def test_batch_at_stretched_pose_is_finite():
    chain = paper_arm()
    Q, U = np.zeros((3, chain.n)), np.tile([0.01, 0.0, 0.0], (3, 1))
    for backend in available_backends():
        assert np.all(np.isfinite(batch_dls_step(chain, Q, U, 0.01, backend=backend)))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"Q": np.zeros((4, 4))}, "Q must have shape"),
        ({"U": np.zeros((4, 2))}, "U must have shape"),
        ({"Z": np.zeros((3, 5))}, "Z must have shape"),
        ({"damping": 0.0}, r"damping must be finite and in \(0.0"),
        ({"Q": np.full((4, 5), np.nan)}, "Q must be finite"),
        ({"backend": "cuda"}, "backend must be one of"),
    ],
)
def test_batch_validation(kwargs, match):
    args = {"Q": np.zeros((4, 5)), "U": np.zeros((4, 3)), "damping": 0.01, "Z": None}
    args.update(kwargs)
    backend = args.pop("backend", "auto")
    with pytest.raises(InvalidInputError, match=match):
        batch_dls_step(paper_arm(), **args, backend=backend)


def test_chain_kinematics_is_the_numpy_forward_kinematics(any_chain):
    """``chain_kinematics`` (the kernels' forward pass) against ``DHChain``'s numpy 4x4 products:
    tool pose, joint axes and points to 1e-13 · reach (same products, another order), and
    ``x, J, w, ∇w`` equal to the compiled kinematics bit for bit (one source)."""
    rng = np.random.default_rng(14)
    chain = any_chain
    params = chain_arrays.DHArrays.from_chain(chain).packed()
    kin = chain_arrays.CompiledKinematics(chain)
    atol = 1e-13 * reach(chain)
    for _ in range(10):
        q = random_q(chain, rng)
        got = chain_arrays.chain_kinematics(params, q)
        axes, points, T = chain._frames(q)
        np.testing.assert_allclose(got.transform(), T, rtol=0, atol=atol)
        np.testing.assert_allclose(got.axes, axes, rtol=0, atol=1e-13)
        np.testing.assert_allclose(got.points, points, rtol=0, atol=atol)
        x, J, w, grad = kin.update(q)
        np.testing.assert_array_equal(got.x, x)
        np.testing.assert_array_equal(got.J, J)
        np.testing.assert_array_equal(got.grad, grad)
        assert got.w == w
    with pytest.raises(InvalidInputError, match="q must be a finite vector"):
        chain_arrays.chain_kinematics(params, np.full(chain.n, np.nan))
