"""DH kinematics: derivatives against finite differences, known poses, input validation."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import central_difference, random_q, reach

from qpik.errors import InvalidInputError, LimitsError, QPIKError
from qpik.robots import DHChain, JointLimits, manipulability_gradient_from, panda, paper_arm, ur5

N_CONFIGS = 4  # random configurations per arm and test
H_STEP = 1e-5  # [rad], central-difference step
# Central differences err by about h²/6 |f'''| (truncation) + ε |f| / h (rounding). For the
# position, the Jacobian and w, every derivative w.r.t. one joint angle is bounded by the arm's
# length scale R (R³ for w, in m³), so with h = 1e-5 rad both terms are ~2e-11 R (measured:
# <= 2e-11 R on these arms). 1e-9 R leaves a factor ~50 while still catching any wrong term,
# which would be of order R.
FD_RTOL = 1e-9  # [-], times R [m] (J, H) or R³ [m³] (∇w)


def _configs(chain: DHChain, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_q(chain, rng) for _ in range(N_CONFIGS)]


# ------------------------------------------------------------------------- derivatives
def test_jacobian_matches_central_differences(builtin_arm: DHChain) -> None:
    tol = FD_RTOL * reach(builtin_arm)  # [m/rad]
    for q in _configs(builtin_arm, seed=1):
        fd = central_difference(builtin_arm.position, q, H_STEP).T  # (3, n)
        np.testing.assert_allclose(builtin_arm.jacobian(q), fd, rtol=0, atol=tol)


def test_hessian_matches_central_differences(builtin_arm: DHChain) -> None:
    tol = FD_RTOL * reach(builtin_arm)  # [m/rad²]
    for q in _configs(builtin_arm, seed=2):
        fd = central_difference(builtin_arm.jacobian, q, H_STEP)  # fd[i] = ∂J/∂q_i, (n, 3, n)
        np.testing.assert_allclose(builtin_arm.hessian(q), fd, rtol=0, atol=tol)


def test_hessian_is_symmetric_in_the_joint_indices(builtin_arm: DHChain) -> None:
    # ∂J_j/∂q_i = ∂²x/∂q_i∂q_j = ∂J_i/∂q_j: H[i][:, j] == H[j][:, i]
    for q in _configs(builtin_arm, seed=3):
        h = builtin_arm.hessian(q)
        np.testing.assert_allclose(h, np.transpose(h, (2, 1, 0)), rtol=0, atol=1e-15)


def test_manipulability_gradient_matches_central_differences(builtin_arm: DHChain) -> None:
    tol = FD_RTOL * reach(builtin_arm) ** 3  # [m³/rad]
    for q in _configs(builtin_arm, seed=4):
        fd = central_difference(builtin_arm.manipulability, q, H_STEP)
        np.testing.assert_allclose(builtin_arm.manipulability_gradient(q), fd, rtol=0, atol=tol)


def test_custom_chain_derivatives_match_central_differences(custom_chain: DHChain) -> None:
    scale = reach(custom_chain) + np.linalg.norm(custom_chain.base[:3, 3])
    for q in _configs(custom_chain, seed=5):
        jac_fd = central_difference(custom_chain.position, q, H_STEP).T
        hess_fd = central_difference(custom_chain.jacobian, q, H_STEP)
        grad_fd = central_difference(custom_chain.manipulability, q, H_STEP)
        np.testing.assert_allclose(custom_chain.jacobian(q), jac_fd, atol=FD_RTOL * scale)
        np.testing.assert_allclose(custom_chain.hessian(q), hess_fd, atol=FD_RTOL * scale)
        grad = custom_chain.manipulability_gradient(q)
        np.testing.assert_allclose(grad, grad_fd, atol=FD_RTOL * scale**3)


def _svd_form(jac: np.ndarray, hess: np.ndarray) -> np.ndarray:
    """∂w/∂q_j = Σ_k (Π_{l≠k} σ_l) u_kᵀ H_j v_k, from dσ_k = u_kᵀ dJ v_k (distinct σ)."""
    u, s, vt = np.linalg.svd(jac, full_matrices=False)
    others = np.array([np.prod(np.delete(s, k)) for k in range(s.size)])
    return np.array([others @ np.einsum("ak,ab,kb->k", u, hj, vt) for hj in hess])


def _trace_form(jac: np.ndarray, hess: np.ndarray) -> np.ndarray:
    """∂w/∂q_j = w tr((J Jᵀ)⁻¹ H_j Jᵀ) (docs/design.md §2)."""
    a = jac @ jac.T
    w = np.sqrt(np.linalg.det(a))
    return np.array([w * np.trace(np.linalg.inv(a) @ hj @ jac.T) for hj in hess])


def test_trace_formula_equals_svd_form_away_from_singularities(builtin_arm: DHChain) -> None:
    # Away from singularities (σ_min/σ_max > 0.05 checked) the inverse costs at most
    # cond² ε ≈ 1e-13 relative, so 1e-10 of the gradient's scale w [m³/rad] is a safe bound.
    for q in _configs(builtin_arm, seed=6):
        jac, hess = builtin_arm.jacobian(q), builtin_arm.hessian(q)
        sigma = np.linalg.svd(jac, compute_uv=False)
        assert sigma[-1] / sigma[0] > 0.05, "random pose unexpectedly near a singularity"
        tol = 1e-10 * builtin_arm.manipulability(q)
        trace, svd_form = _trace_form(jac, hess), _svd_form(jac, hess)
        np.testing.assert_allclose(trace, svd_form, rtol=0, atol=tol)
        np.testing.assert_allclose(builtin_arm.manipulability_gradient(q), svd_form, atol=tol)
        np.testing.assert_allclose(manipulability_gradient_from(jac, hess), svd_form, atol=tol)


def test_gradient_near_a_singularity_matches_svd_form_and_differences() -> None:
    # δ = 1e-6 rad from the stretched pose: σ_3 ≈ 7e-8 m, w ≈ 2e-9 m³, cond(J Jᵀ) ≈ 6e12, where
    # the trace form loses ~1e-5 of ∇w and the SVD form does not. w has a kink at the
    # singularity, so its third derivative is ~|∇w| / δ² and the step must be h << δ: with
    # h = δ / 1000 the truncation (h/δ)²/6 |∇w| ≈ 2e-7 |∇w| dominates the rounding
    # (ε σ_1² σ_2 / h ≈ 1e-11 m³/rad, w taken as the product of the singular values, since
    # sqrt(det(J Jᵀ)) loses 2e-5 of w here). Tolerance 1e-6 |∇w|.
    arm = paper_arm()
    delta = 1e-6  # [rad]
    q = np.array([0.3, delta, -delta, 2 * delta, delta])
    jac, hess = arm.jacobian(q), arm.hessian(q)
    grad = arm.manipulability_gradient(q)
    tol = 1e-6 * np.linalg.norm(grad)  # [m³/rad]
    np.testing.assert_allclose(grad, _svd_form(jac, hess), rtol=0, atol=tol)

    def w_svd(qq: np.ndarray) -> float:
        return float(np.prod(np.linalg.svd(arm.jacobian(qq), compute_uv=False)))

    fd = central_difference(w_svd, q, delta / 1000)
    np.testing.assert_allclose(grad, fd, rtol=0, atol=tol)


def test_kinematics_bundle_equals_the_separate_calls(builtin_arm: DHChain) -> None:
    for q in _configs(builtin_arm, seed=7):
        x, jac, w, grad = builtin_arm.kinematics(q)
        x2, jac2 = builtin_arm.position_and_jacobian(q)
        np.testing.assert_array_equal(x, builtin_arm.position(q))
        np.testing.assert_array_equal(x2, x)
        np.testing.assert_array_equal(jac, builtin_arm.jacobian(q))
        np.testing.assert_array_equal(jac2, jac)
        np.testing.assert_array_equal(grad, builtin_arm.manipulability_gradient(q))
        np.testing.assert_array_equal(builtin_arm.transform(q)[:3, 3], x)
        # w: product of singular values vs sqrt(det(J Jᵀ)); both exact to rounding [m³]
        assert w == pytest.approx(builtin_arm.manipulability(q), rel=1e-12)


def test_fewer_joints_than_task_dimensions_has_zero_manipulability() -> None:
    # n = 2 < m = 3: det(J Jᵀ) = 0 identically, so w and ∇w are exactly 0 on every path.
    chain = DHChain([(0.0, 0.1, 0.0), (0.0, 0.1, 0.0)], JointLimits.create(2, -1, 1, 1, 1))
    q = np.array([0.3, 0.5])
    _, _, w, grad = chain.kinematics(q)
    assert w == 0.0
    assert chain.manipulability(q) == 0.0
    np.testing.assert_array_equal(grad, np.zeros(2))
    np.testing.assert_array_equal(chain.manipulability_gradient(q), np.zeros(2))


# ------------------------------------------------------------------------- known poses
def test_paper_arm_home_is_stretched_along_x() -> None:
    # q = 0: all links along x, 45 + 35 + 30 + 25 mm = 0.135 m; exact up to float summation.
    np.testing.assert_allclose(paper_arm().position(np.zeros(5)), [0.135, 0, 0], atol=1e-15)


def test_paper_arm_at_half_a_radian_by_hand_is_not_the_papers_point() -> None:
    # Joint 1 (α = π/2) turns the vertical plane of joints 2–5 about z; in that plane the link
    # of length L_k makes the cumulative angle φ_k = 0.5 k (k = 1..4) with the horizontal:
    # r = Σ L_k cos φ_k, z = Σ L_k sin φ_k, and x = r cos q1, y = r sin q1.
    lengths = np.array([45.0, 35.0, 30.0, 25.0])  # [mm]
    phi = 0.5 * np.arange(1, 5)  # [rad]
    r, z = lengths @ np.cos(phi), lengths @ np.sin(phi)
    by_hand = np.array([r * np.cos(0.5), r * np.sin(0.5), z])  # [mm]
    x = 1e3 * paper_arm().position(np.full(5, 0.5))  # [mm]
    np.testing.assert_allclose(x, by_hand, rtol=0, atol=1e-12)
    np.testing.assert_allclose(x, [43.98, 24.03, 103.68], rtol=0, atol=0.01)
    # The paper reports (35.4, 19.3, 130.1) mm for this pose. That point is 136.2 mm from the
    # base, beyond the total reach of 135 mm, so no pose of Table 1's arm reaches it; the
    # paper's 4-entry q_home (for a 5-joint arm) suggests a different setup. We keep Table 1.
    papers = np.array([35.4, 19.3, 130.1])  # [mm]
    assert np.linalg.norm(papers) > lengths.sum() + 1.0
    assert np.linalg.norm(x - papers) > 10.0  # [mm]


def test_ur5_home_by_hand() -> None:
    # q = 0: frame 1 has z1 = -y, so the upper arm and forearm lie along x (a2 + a3 < 0), d4
    # runs along z3 = -y, d5 along z4 = -z (α4 = π/2) and d6 along z5 = -y (α5 = -π/2).
    x = ur5().position(np.zeros(6))
    np.testing.assert_allclose(x, [-0.425 - 0.39225, -(0.10915 + 0.0823), 0.089159 - 0.09465])
    np.testing.assert_allclose(x, [-0.81725, -0.19145, -0.005491], rtol=0, atol=1e-15)


def test_ur5_arm_pointing_up_by_hand() -> None:
    # q2 = -π/2: joint 2 turns about z1 = -y by -π/2, so x2 = x3 = -z and a2 + a3 < 0 lift the
    # wrist to d1 + 0.425 + 0.39225 above the base. Wrist frames: z3 = -y (d4 along -y),
    # z4 = -x (d5 along -x), z5 = -y (d6 along -y).
    x = ur5().position([0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0])
    by_hand = [-0.09465, -(0.10915 + 0.0823), 0.089159 + 0.425 + 0.39225]
    np.testing.assert_allclose(x, by_hand, rtol=0, atol=1e-15)


def test_panda_home_by_hand() -> None:
    # q = 0: joints stacked along z (0.333 + 0.316 + 0.384 m), a3 - a4 = 0 and a6 = 0.088 m
    # along x, the flange 0.107 m pointing down: z = 1.033 - 0.107 = 0.926 m.
    np.testing.assert_allclose(panda().position(np.zeros(7)), [0.088, 0, 0.926], atol=1e-15)


def test_panda_elbow_at_right_angle_by_hand() -> None:
    # q4 = -π/2, others 0 (inside the limits, q4 ∈ [-3.0718, -0.0698]). Shoulder at z = 0.333,
    # elbow (joint 4) at (0.0825, 0, 0.649) with axis z4 = -y. Turning the forearm by -π/2
    # about -y (= +π/2 about +y) maps +x -> -z and -z -> -x: the -0.0825 offset along x4 = -z
    # lifts joint 5 to z = 0.7315 m, the forearm's 0.384 m (along z5 = +x) reaches
    # x = 0.4665 m, the 0.088 m offset (along x6 = -z) drops to z = 0.6435 m, and the flange
    # points back (z7 = -x): x = 0.4665 - 0.107 = 0.3595 m.
    x = panda().position([0.0, 0.0, 0.0, -np.pi / 2, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(x, [0.3595, 0.0, 0.6435], rtol=0, atol=1e-15)
    # q4 = 0 (outside the q4 range) is still a valid FK input: the home pose above.
    assert not panda().limits.q_min[3] <= 0.0 <= panda().limits.q_max[3]


def test_stretched_paper_arm_is_singular_with_a_finite_gradient() -> None:
    arm = paper_arm()
    q = np.zeros(5)  # all links along x: J has rank 2
    assert arm.manipulability(q) == pytest.approx(0.0, abs=1e-18)  # [m³]; w ~ (0.1 m)³ away
    grad = arm.manipulability_gradient(q)
    assert np.all(np.isfinite(grad))
    assert np.linalg.norm(grad) > 1e-5  # [m³/rad]: points away from the singularity
    _, _, w, grad2 = arm.kinematics(q)
    assert w == pytest.approx(0.0, abs=1e-18)
    np.testing.assert_array_equal(grad2, grad)
    # one-sided: a small step along the gradient raises w at first order
    step, slope = 1e-4, np.linalg.norm(grad)  # [rad], [m³/rad]
    assert arm.manipulability(q + step * grad / slope) > 0.5 * step * slope


# ------------------------------------------------------------------------- bad input
KINEMATICS_METHODS = [
    "position",
    "jacobian",
    "transform",
    "hessian",
    "manipulability",
    "manipulability_gradient",
    "kinematics",
    "position_and_jacobian",
]


@pytest.mark.parametrize("method", KINEMATICS_METHODS)
@pytest.mark.parametrize(
    ("q", "message"),
    [
        (np.zeros(4), r"q must have shape \(5,\), got shape \(4,\)"),
        (np.zeros((5, 1)), r"q must have shape \(5,\)"),
        ([0, 0, np.nan, 0, 0], "q must be finite"),
        ([0, 0, 0, np.inf, 0], "q must be finite"),
        (["a", 0, 0, 0, 0], "q must be a numeric array"),
    ],
)
def test_bad_q_is_rejected_naming_q(method: str, q: object, message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        getattr(paper_arm(), method)(q)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"q_min": [0, 1, 0], "q_max": [1, 0.5, 1]}, r"q_min must be <= q_max.*joint 1"),
        ({"v_max": [1, -1, 1]}, r"v_max must be finite and > 0.*joint 1: v_max=-1"),
        ({"a_max": 0.0}, r"a_max must be finite and > 0.*joint 0"),
        ({"j_max": np.inf}, r"j_max must be finite and > 0"),
        ({"q_max": [1, np.nan, 1]}, "q_max must not contain NaN"),
        ({"v_max": [np.nan, 1, 1]}, "v_max must not contain NaN"),
        ({"q_min": [0, 0]}, r"q_min must be a scalar or have shape \(3,\), got shape \(2,\)"),
        ({"a_max": "fast"}, "a_max must be numeric"),
    ],
)
def test_bad_limits_are_rejected_naming_the_field(kwargs: dict, message: str) -> None:
    args = {"q_min": -1.0, "q_max": 1.0, "v_max": 1.0, "a_max": 10.0, "j_max": 100.0} | kwargs
    with pytest.raises(LimitsError, match=message) as info:
        JointLimits.create(3, **args)
    assert isinstance(info.value, QPIKError)


def test_joint_count_must_be_positive() -> None:
    with pytest.raises(InvalidInputError, match="n must be a positive integer, got 0"):
        JointLimits.create(0, -1, 1, 1, 1)


LIM2 = JointLimits.create(2, -1.0, 1.0, 1.0, 10.0)
ROW = (0.0, 0.1, 0.0)


@pytest.mark.parametrize(
    ("rows", "limits", "kwargs", "message"),
    [
        ([ROW, (0.0, 0.1)], LIM2, {}, r"DH row 1 must be \(d, a, alpha\[, offset\]\), got 2"),
        ([ROW, (0, 0, 0, 0, 0)], LIM2, {}, r"DH row 1 must be .*got 5 values"),
        ([(np.nan, 0.1, 0.0), ROW], LIM2, {}, "DH row 0 must be finite"),
        ([ROW, (0.0, np.inf, 0.0)], LIM2, {}, "DH row 1 must be finite"),
        ([("abc", 0.1, 0.0), ROW], LIM2, {}, "DH row 0 must be numeric"),
        ([], LIM2, {}, "DH table must have at least one row"),
        ([ROW, ROW, ROW], LIM2, {}, "limits are for 2 joints but the DH table has 3 rows"),
        ([ROW, ROW], {"q_min": -1}, {}, "limits must be a JointLimits, got dict"),
        ([ROW, ROW], LIM2, {"convention": "craig"}, "convention must be one of"),
        ([ROW, ROW], LIM2, {"base": np.eye(3)}, "base must be a finite 4x4"),
        ([ROW, ROW], LIM2, {"tool": np.full((4, 4), np.nan)}, "tool must be a finite 4x4"),
        ([ROW, ROW], LIM2, {"tool": np.diag([1, 1, -1, 1.0])}, "tool must be a rigid"),
        ([ROW, ROW], LIM2, {"base": 2 * np.eye(4)}, "base must be a rigid"),
    ],
)
def test_malformed_chains_are_rejected_naming_the_problem(
    rows: list, limits: object, kwargs: dict, message: str
) -> None:
    with pytest.raises(InvalidInputError, match=message):
        DHChain(rows, limits, **kwargs)  # type: ignore[arg-type]
