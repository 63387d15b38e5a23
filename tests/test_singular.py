"""Singular and degenerate cases, and unreachable targets: bounded output, documented status.

Statuses (see :mod:`qpik.controller`, "Unreachable commands", and docs/guarantees.md):

* stretched arm (``w = 0``), command along the lost direction: UNREACHABLE, output bounded;
* stretched arm, target inward on its axis (a saddle of the distance): UNREACHABLE and stuck
  with ``k = 0``; the null-space term ``k ∇w`` (finite at ``w = 0``) takes it out and it converges;
* target exactly at the base (joint 1's column of ``J`` vanishes there): reached from a generic
  pose (OPTIMAL at the end); from a folded collinear pose the arm stays on a stationary point
  15 mm away and says UNREACHABLE;
* zero-length links (``J = 0``): the command is the secondary motion clipped into the box,
  UNREACHABLE for any ``u ≠ 0``, also with ``λ = 0``;
* unreachable targets (beyond the reach, or behind a position limit — QP only, the DLS
  reference ignores limits): the loop converges to the closest reachable point (computed
  analytically here) and says UNREACHABLE; with little damping it may relay about a stretched
  pose, the end effector staying within microns of that point.
"""

from __future__ import annotations

import numpy as np
import pytest

import qpik
from qpik import ControllerConfig, DLSController, QPController, StepStatus
from qpik.robots import DHChain, JointLimits

PAPER = qpik.robots.paper_arm()  # reach 0.135 m, v_max 1 rad/s, a_max 10 rad/s²
DT = 1e-3  # [s]
GAIN = 20.0  # K [1/s]


def closed_loop(robot, ctrl, q, target, steps, u_max=np.inf):  # type: ignore[no-untyped-def]
    """``steps`` steps of ``u = K (x_d − x)`` (saturated at ``u_max`` [m/s]) on a lag-free
    kinematic plant. Returns the final ``(q, v)`` and the step results; asserts the joint
    limits on every step of the QP controllers.

    On the paper arm (0.135 m reach) the unsaturated command is at most ~3 m/s, which the
    joints follow; on metre-size arms a ~20 m/s command makes the QP relay about a singular
    pose (see the last test) and ``u_max`` is what makes it converge (docs/guarantees.md).
    """
    lim = ctrl.limits
    v = np.zeros(robot.n)
    results = []
    for k in range(steps):
        u = GAIN * (target - robot.position(q))
        norm = np.linalg.norm(u)
        if norm > u_max:
            u *= u_max / norm
        res = ctrl.step(q, v, u)
        assert np.all(np.isfinite(res.v)), k
        if isinstance(ctrl, QPController):  # the DLS reference has no bounds to check
            assert res.box.contains(res.v), k
            assert np.all(np.abs(res.v - v) <= lim.a_max * DT * (1 + 1e-9)), k
            assert np.all(np.abs(res.v) <= lim.v_max * (1 + 1e-12)), (k, res.v)
        v = res.v
        q = q + v * DT
        if isinstance(ctrl, QPController):
            assert np.all(q <= lim.q_max + 1e-12) and np.all(q >= lim.q_min - 1e-12), (k, q)
        results.append(res)
    return q, v, results


def _controllers(robot, **cfg):  # type: ignore[no-untyped-def]
    base = {"damping": 0.01, "dt": DT, **cfg}
    return {
        "qp_weighted": QPController(robot, ControllerConfig(**base)),
        "qp_strict": QPController(robot, ControllerConfig(**base, priority="strict")),
        "dls": DLSController(robot, ControllerConfig(**base)),
    }


# ---------------------------------------------------------------------------- stretched arm
@pytest.mark.parametrize("arm", ["paper_arm", "ur5", "panda"])
def test_singular_pose_gives_finite_gradient_and_bounded_commands(arm: str) -> None:
    robot = qpik.robots.BUILTIN[arm]()
    # paper arm and UR5 stretched at q = 0 (panda: 0 is outside joint 4's range; its
    # q4 = -0.0698 pose is near the stretched one); all are at or near w = 0
    q = np.zeros(robot.n) if arm != "panda" else np.array([0, 0, 0, -0.0698, 0, 0, 0])
    _x, J, w, grad = robot.kinematics(q)
    sigma = np.linalg.svd(J, compute_uv=False)
    assert np.all(np.isfinite(grad)) and np.isfinite(w)
    assert w <= 1.1 * np.prod(sigma) + 1e-18  # w = Π σ_i, zero at the singularity
    lam = 0.01
    u = 0.5 * np.linalg.svd(J)[0][:, -1]  # 0.5 m/s along the weakest direction
    for name, ctrl in _controllers(robot, nullspace_gain=300.0).items():
        res = ctrl.step(q, np.zeros(robot.n), u)
        assert np.all(np.isfinite(res.v)), name
        if name == "dls":
            # ‖J_λ‖ ≤ 1/(2λ) and ‖I − J_λ J‖ ≤ 1: bounded however singular J is
            bound = np.linalg.norm(u) / (2 * lam) + 300.0 * np.linalg.norm(grad)
            assert np.linalg.norm(res.v) <= bound * (1 + 1e-12)
        else:
            assert res.box.contains(res.v)


@pytest.mark.parametrize("name", ["qp_weighted", "qp_strict", "dls"])
def test_stretched_arm_pushed_outward_is_unreachable(name: str) -> None:
    ctrl = _controllers(PAPER)[name]
    res = ctrl.step(np.zeros(5), np.zeros(5), np.array([0.2, 0.0, 0.0]))  # along the arm
    assert PAPER.manipulability(np.zeros(5)) == 0.0
    assert res.status is StepStatus.UNREACHABLE and res.unreachable
    assert np.all(np.isfinite(res.v)) and np.linalg.norm(res.v) < 1e-9  # nothing to do


def test_stretched_arm_with_target_on_its_axis_needs_the_null_space_term() -> None:
    target = np.array([0.1, 0.0, 0.0])  # reachable, straight inward along the stretched arm
    stuck = QPController(PAPER, ControllerConfig(damping=0.01))
    q, _v, res = closed_loop(PAPER, stuck, np.zeros(5), target, 300)
    assert res[-1].status is StepStatus.UNREACHABLE  # a saddle: no first-order progress
    assert np.linalg.norm(PAPER.position(q) - target) == pytest.approx(0.035, abs=1e-12)
    # ∇w at w = 0 is the finite one-sided derivative: the null space bends the arm out
    free = QPController(PAPER, ControllerConfig(damping=0.01, nullspace_gain=300.0))
    q, _v, res = closed_loop(PAPER, free, np.zeros(5), target, 3000)
    assert PAPER.manipulability(q) > 1e-4  # [m³], left the singularity
    assert np.linalg.norm(PAPER.position(q) - target) < 1e-4  # [m]
    assert res[-1].status in (StepStatus.OPTIMAL, StepStatus.BOUND_LIMITED)


# --------------------------------------------------------------------------- target at base
def test_target_exactly_at_the_base() -> None:
    base = np.zeros(3)  # the paper arm's base; joint 1's column of J is 0 there
    ctrl = QPController(PAPER, ControllerConfig(damping=0.01))
    q, _v, res = closed_loop(PAPER, ctrl, np.full(5, 0.5), base, 2500)
    assert np.linalg.norm(PAPER.position(q)) < 1e-6  # reached (45 mm < 35 + 30 + 25 mm)
    assert np.all(PAPER.jacobian(q)[:, 0] == pytest.approx(0.0, abs=1e-6))
    assert res[-1].status in (StepStatus.OPTIMAL, StepStatus.BOUND_LIMITED)
    # from the folded collinear pose (45 − 35 + 30 − 25 = 15 mm from the base, w = 0) the
    # error is orthogonal to every joint motion: a stationary point, reported as such
    folded = np.array([0.0, 0.0, np.pi, np.pi, np.pi])
    q, _v, res = closed_loop(PAPER, ctrl, folded, base, 200)
    assert np.linalg.norm(PAPER.position(q)) == pytest.approx(0.015, abs=1e-9)
    assert all(r.status is StepStatus.UNREACHABLE for r in res)


# ---------------------------------------------------------------------- zero-length links
@pytest.mark.parametrize("lam", [0.0, 0.01])
@pytest.mark.parametrize("priority", ["weighted", "strict"])
def test_chain_of_zero_length_links(lam: float, priority: str) -> None:
    n = 4
    chain = DHChain([(0.0, 0.0, 0.3 * i) for i in range(n)], JointLimits.create(n, -1, 1, 1, 10))
    q = np.array([0.1, -0.2, 0.3, 0.9995])
    _x, J, w, grad = chain.kinematics(q)
    assert np.all(J == 0.0) and w == 0.0 and np.all(grad == 0.0)
    z = np.array([0.5, -0.5, 2.0, 1.0])  # [rad/s]
    u = np.array([0.1, 0.0, 0.0])
    ctrl = QPController(chain, ControllerConfig(damping=lam, priority=priority))
    res = ctrl.step(q, np.zeros(n), u, z)
    assert res.unreachable and res.status in (StepStatus.UNREACHABLE, StepStatus.FALLBACK)
    assert res.box.contains(res.v) and np.all(np.isfinite(res.v))
    if lam > 0 and priority == "weighted":
        # J = 0: the objective is ½λ²‖v − z‖², so v is z clipped into the box
        np.testing.assert_allclose(res.v, res.box.clip(z), atol=1e-9)
    dls = DLSController(chain, ControllerConfig(damping=lam)).step(q, np.zeros(n), u, z)
    np.testing.assert_array_equal(dls.v, z)  # v = z + Jᵀ(...) = z exactly
    assert dls.status is StepStatus.UNREACHABLE


def test_zero_length_link_inside_a_chain(custom_chain: DHChain) -> None:
    """conftest's offset chain has a zero-length link (row 2); a reachable target is reached."""
    q0 = np.array([0.1, 0.2, 0.3, -0.2, 0.4])
    target = custom_chain.position(q0 + 0.2)
    ctrl = QPController(custom_chain, ControllerConfig(damping=0.01))
    q, _v, res = closed_loop(custom_chain, ctrl, q0, target, 1500)
    assert np.linalg.norm(custom_chain.position(q) - target) < 1e-6
    assert not res[-1].unreachable


# ---------------------------------------------------------------------- unreachable targets
@pytest.mark.parametrize(
    ("name", "lam", "tol"),
    [
        ("dls", 0.01, 1e-9),
        ("qp_weighted", 0.02, 1e-9),
        # λ = 0.01 m (weighted) and the strict form (whose stage 1 is damped only by
        # ε = 1e-5 m): near the stretched pose the per-step gain σ‖u‖/(σ² + λ²) exceeds the
        # discrete-time stability limit, the joints relay inside the box (|v| up to ~0.7 rad/s)
        # and the end effector, second-order in the bending, stays within microns of the
        # closest point: measured ≤ 6e-6 m over 2.5 s; 1e-5 m bounds it.
        ("qp_weighted", 0.01, 1e-5),
        ("qp_strict", 0.01, 1e-5),
    ],
)
def test_target_beyond_reach_converges_to_the_closest_point(name: str, lam: float, tol: float):
    direction = np.array([0.6, 0.3, 0.74]) / np.linalg.norm([0.6, 0.3, 0.74])
    target = 0.3 * direction  # 0.3 m from the base, reach 0.135 m
    closest = 0.135 * direction  # the reachable set is the ball of radius 0.135 m
    ctrl = _controllers(PAPER, damping=lam)[name]
    q, _v, res = closed_loop(PAPER, ctrl, np.array([0.3, 0.6, -0.4, 0.5, 0.2]), target, 2500)
    assert np.linalg.norm(PAPER.position(q) - closest) < tol  # [m]
    assert res[-1].status is StepStatus.UNREACHABLE
    assert not res[0].unreachable  # not at the start, where progress was possible
    first = next(i for i, r in enumerate(res) if r.unreachable)
    share = np.mean([r.unreachable for r in res[first:]])
    assert share > 0.95  # once converged it stays flagged (a relaying QP may flicker)


def test_target_behind_a_position_limit_converges_to_the_closest_point() -> None:
    lim = PAPER.limits.with_overrides(q_min=[-0.2, *[-np.pi] * 4], q_max=[0.2, *[np.pi] * 4])
    robot = PAPER.with_limits(lim)  # joint 1 (azimuth) limited to ±0.2 rad
    rho, h, phi = 0.08, 0.03, 1.0  # target: horizontal radius, height [m], azimuth [rad]
    target = np.array([rho * np.cos(phi), rho * np.sin(phi), h])
    # reachable set: the vertical half-planes at azimuth |φ| ≤ 0.2 rad, discs of 0.135 m; the
    # closest point is the projection onto the plane φ = 0.2 (inside the disc here)
    r_in = rho * np.cos(phi - 0.2)
    closest = np.array([r_in * np.cos(0.2), r_in * np.sin(0.2), h])
    for name, ctrl in _controllers(robot).items():
        if name == "dls":  # the unbounded reference ignores position limits: it reaches x_d
            continue
        q, _v, res = closed_loop(robot, ctrl, np.array([0.0, 0.5, 0.5, 0.5, 0.5]), target, 2000)
        assert np.linalg.norm(robot.position(q) - closest) < 1e-6, name
        assert q[0] == pytest.approx(0.2, abs=1e-9)  # pressed against the limit, not beyond
        assert res[-1].status is StepStatus.UNREACHABLE, name


def test_huge_command_toward_an_unreachable_target_still_keeps_the_limits() -> None:
    """Unsaturated ``u = K e`` of ~20 m/s: the QP saturates and may oscillate (relay-like)
    about the stretched pose instead of converging (docs/guarantees.md); the limits hold."""
    robot = qpik.robots.ur5()
    ctrl = QPController(robot, ControllerConfig(damping=0.01, dt=DT))
    lim = robot.limits
    q, v = np.full(6, 0.3), np.zeros(6)
    target = robot.position(q) / np.linalg.norm(robot.position(q)) * 2.0  # [m], reach ~0.95
    for k in range(2000):
        res = ctrl.step(q, v, GAIN * (target - robot.position(q)))
        assert res.box.contains(res.v) and np.all(np.isfinite(res.v)), k
        assert np.all(np.abs(res.v - v) <= lim.a_max * DT * (1 + 1e-9)), k
        v = res.v
        q = q + v * DT
        assert np.all(np.abs(v) <= lim.v_max * (1 + 1e-12))
        assert np.all(q <= lim.q_max + 1e-12) and np.all(q >= lim.q_min - 1e-12)
