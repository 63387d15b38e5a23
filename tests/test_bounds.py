"""The never-empty joint box (docs/design.md §5)."""

from __future__ import annotations

import numpy as np
import pytest

from qpik.bounds import BoundSource, braking_distance, braking_velocity, joint_box
from qpik.robots import JointLimits


def _simulated_stop(v: float, a: float, dt: float) -> float:
    """Distance of one step at v, then steps decelerating by a·dt until the speed is ≤ 0."""
    dist = 0.0
    while v > 0:
        dist += v * dt
        v -= a * dt
    return dist


@pytest.mark.parametrize("v", [0.0, 3e-4, 0.01, 0.0105, 0.37, 1.0, 2.5])  # [rad/s]
def test_braking_distance_matches_simulated_stop(v: float) -> None:
    a, dt = 10.0, 1e-3
    sim = _simulated_stop(v, a, dt)
    assert braking_distance(np.array([v]), np.array([a]), dt)[0] == pytest.approx(sim, abs=1e-12)


def test_braking_velocity_inverts_distance() -> None:
    rng = np.random.default_rng(0)
    a, dt = np.full(200, 7.5), 1e-3
    s = rng.uniform(0, 0.5, 200)  # [rad]
    v = braking_velocity(s, a, dt)
    d = braking_distance(v, a, dt)
    assert np.all(d <= s + 1e-14)  # admissible...
    assert np.all(braking_distance(v + 1e-9, a, dt) > s - 1e-14)  # ...and the largest
    # the continuous rule v = sqrt(2 a s) allows more than the sampled stop can absorb
    assert np.all(np.sqrt(2 * a * s) > v)


def _limits(n: int = 3) -> JointLimits:
    return JointLimits.create(n, -1.0, 1.0, 2.0, 10.0, 1000.0)


def test_box_is_never_empty_over_random_states() -> None:
    rng = np.random.default_rng(1)
    lim = _limits(4)
    for _ in range(5000):
        q = rng.uniform(-3, 3, 4)  # includes states far outside [-1, 1]
        v_prev = rng.uniform(-6, 6, 4)  # includes speeds beyond v_max = 2
        a_prev = rng.uniform(-40, 40, 4)
        box = joint_box(q, v_prev, 1e-3, lim, a_prev, use_jerk=bool(rng.integers(2)))
        assert np.all(box.lo <= box.hi)
        # acceleration has precedence: the box always lies in the acceleration interval
        assert np.all(box.lo >= v_prev - 10.0 * 1e-3 - 1e-12)
        assert np.all(box.hi <= v_prev + 10.0 * 1e-3 + 1e-12)


def test_interior_state_gets_velocity_and_acceleration_bounds() -> None:
    lim = _limits(1)
    box = joint_box(np.zeros(1), np.zeros(1), 1e-3, lim)
    assert box.lo[0] == pytest.approx(-0.01) and box.hi[0] == pytest.approx(0.01)
    assert box.hi_source[0] == BoundSource.ACCELERATION
    box = joint_box(np.zeros(1), np.array([1.995]), 1e-3, lim)
    assert box.hi[0] == pytest.approx(2.0) and box.hi_source[0] == BoundSource.VELOCITY


def test_too_fast_joint_brakes_at_a_max() -> None:
    box = joint_box(np.zeros(1), np.array([3.0]), 1e-3, _limits(1))
    assert box.lo[0] == box.hi[0] == pytest.approx(3.0 - 0.01)


def test_outside_position_limit_returns() -> None:
    box = joint_box(np.array([1.2]), np.zeros(1), 1e-3, _limits(1))
    assert box.hi[0] == pytest.approx(-0.01)  # moving back as fast as a_max allows
    box = joint_box(np.array([-1.2]), np.zeros(1), 1e-3, _limits(1))
    assert box.lo[0] == pytest.approx(0.01)


def test_near_limit_braking_bound_is_exact() -> None:
    lim = _limits(1)
    q = np.array([1.0 - 0.02])  # 20 mrad from q_max
    box = joint_box(q, np.array([0.62]), 1e-3, lim)  # braking speed 0.6275 lies in [0.61, 0.63]
    assert box.hi_source[0] == BoundSource.POSITION
    # moving at box.hi then braking at a_max ends exactly at q_max (not beyond)
    stop = q[0] + _simulated_stop(box.hi[0], 10.0, 1e-3)
    assert stop <= 1.0 + 1e-12
    assert stop >= 1.0 - 10.0 * 1e-6  # tight to within one a·dt² step


def test_jerk_bound_is_applied_and_relaxed_when_it_cannot_hold() -> None:
    lim = _limits(1)
    box = joint_box(np.zeros(1), np.zeros(1), 1e-3, lim, np.zeros(1), use_jerk=True)
    # |a| ≤ j dt = 1 rad/s² over one step -> |Δv| ≤ 1e-3 rad/s
    assert box.hi[0] == pytest.approx(1e-3) and box.hi_source[0] == BoundSource.JERK
    assert not box.jerk_relaxed[0]
    # braking demanded at full a_max while the previous acceleration was +a_max: jerk must give
    box = joint_box(np.zeros(1), np.array([3.0]), 1e-3, lim, np.array([10.0]), use_jerk=True)
    assert box.jerk_relaxed[0] and box.lo[0] == box.hi[0]
