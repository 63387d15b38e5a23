"""Trajectories: formulas, derivatives (finite differences), the time warp keeps the path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qpik.errors import InvalidInputError
from qpik.trajectory import (
    MIN_JERK_PEAK_ACCELERATION,
    MIN_JERK_PEAK_VELOCITY,
    Ellipse,
    Segment,
    TimeWarp,
    minimum_jerk,
    minimum_jerk_duration,
    segment_distance,
)

START = np.array([0.070, 0.030, 0.060])  # [m]
H = 1e-5  # [s] central-difference step
# Central differences of a trajectory with position scale ~0.1 m and time scale ~1 s: truncation
# h²/6·|x'''| ~ 1e-11 and rounding ε|x|/h ~ 2e-12, so 1e-8 (m/s or m/s²) leaves ample margin.
FD_TOL = 1e-8


def paper_ellipse() -> Ellipse:
    return Ellipse(START, (0.020, 0.010), (1, 0, 0), (0, 1, 0), period=5.0)


def central(f, t: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    return (f(t + H) - f(t - H)) / (2 * H)


def check_derivatives(traj, times) -> None:  # type: ignore[no-untyped-def]
    for t in times:
        s = traj.sample(t)
        np.testing.assert_allclose(central(traj.position, t), s.velocity, atol=FD_TOL)
        vel = lambda tt: traj.sample(tt).velocity  # noqa: E731
        np.testing.assert_allclose(central(vel, t), s.acceleration, atol=FD_TOL)


def test_ellipse_geometry() -> None:
    e = paper_ellipse()
    np.testing.assert_allclose(e.position(0.0), START, atol=1e-15)
    np.testing.assert_allclose(e.position(5.0), START, atol=1e-15)  # one period
    np.testing.assert_allclose(e.center, [0.050, 0.030, 0.060], atol=1e-15)
    pts = e.positions(np.linspace(0, 5, 101))
    rel = pts - e.center
    np.testing.assert_allclose(rel @ e.normal, 0.0, atol=1e-15)  # planar
    # on the ellipse: (x/a)² + (y/b)² = 1
    np.testing.assert_allclose((rel[:, 0] / 0.02) ** 2 + (rel[:, 1] / 0.01) ** 2, 1.0, rtol=1e-12)
    assert e.peak_speed() == pytest.approx(2 * math.pi / 5 * 0.02)
    # counter-clockwise about +z: starts moving towards +y
    assert e.sample(0.0).velocity[1] > 0


def test_ellipse_derivatives() -> None:
    check_derivatives(paper_ellipse(), [0.0, 0.3, 1.7, 4.2])
    tilted = Ellipse(START, (0.02, 0.01), (1, 1, 0), (0, 0, 1), period=2.0, phase=0.7)
    check_derivatives(tilted, [0.1, 1.3])
    np.testing.assert_allclose(tilted.position(0.0), START, atol=1e-15)


def test_minimum_jerk_profile() -> None:
    assert minimum_jerk(0.0) == (0.0, 0.0, 0.0)
    assert minimum_jerk(1.0) == (1.0, 0.0, 0.0)
    u = np.linspace(0, 1, 20001)
    vals = np.array([minimum_jerk(x) for x in u])
    assert vals[:, 1].max() == pytest.approx(MIN_JERK_PEAK_VELOCITY, rel=1e-8)
    assert np.abs(vals[:, 2]).max() == pytest.approx(MIN_JERK_PEAK_ACCELERATION, rel=1e-6)


def test_segment() -> None:
    p1 = START + np.array([0.01, -0.02, 0.03])
    seg = Segment(START, p1, 1.5)
    np.testing.assert_allclose(seg.position(0.0), START)
    np.testing.assert_allclose(seg.position(1.5), p1)
    np.testing.assert_allclose(seg.position(9.0), p1)  # rests after
    for t in (0.0, 1.5):
        s = seg.sample(t)
        np.testing.assert_allclose(s.velocity, 0.0, atol=1e-15)
        np.testing.assert_allclose(s.acceleration, 0.0, atol=1e-15)
    check_derivatives(seg, [0.2, 0.75, 1.3])
    # every point on the line
    assert np.max(seg.distance(seg.positions(np.linspace(0, 1.5, 50)))) < 1e-15


def test_minimum_jerk_duration_hits_the_binding_limit() -> None:
    length, v, a = 0.05, 0.04, 0.5  # [m], [m/s], [m/s²]
    T = minimum_jerk_duration(length, v, a)
    seg = Segment(np.zeros(3), [length, 0, 0], T)
    ts = np.linspace(0, T, 4001)
    speed = max(np.linalg.norm(seg.sample(t).velocity) for t in ts)
    accel = max(np.linalg.norm(seg.sample(t).acceleration) for t in ts)
    assert speed <= v * (1 + 1e-9) and accel <= a * (1 + 1e-9)
    assert max(speed / v, accel / a) == pytest.approx(1.0, rel=1e-5)  # one of them binds
    assert minimum_jerk_duration(1.0, 1.0, 1.0, j_max=1e-3) == pytest.approx((60e3) ** (1 / 3))


def test_time_warp_keeps_the_path_and_starts_at_rest() -> None:
    base = paper_ellipse()
    warp = TimeWarp(base, ramp_time=0.5)
    s0 = warp.sample(0.0)
    np.testing.assert_allclose(s0.position, START)
    np.testing.assert_allclose(s0.velocity, 0.0, atol=1e-15)
    np.testing.assert_allclose(s0.acceleration, 0.0, atol=1e-15)
    for t in (0.1, 0.37, 0.5, 2.0):  # same path: x_w(t) = x(σ(t))
        sig = warp.clock(t)[0]
        np.testing.assert_allclose(warp.position(t), base.position(sig), atol=1e-15)
    # after the ramp: nominal speed, clock shifted by T_r/2
    np.testing.assert_allclose(warp.sample(2.0).velocity, base.sample(1.75).velocity, atol=1e-15)
    check_derivatives(warp, [0.05, 0.25, 0.49, 0.51, 1.0])
    # σ̇, σ̈ continuous at the end of the ramp
    before, after = warp.clock(0.5 - 1e-9), warp.clock(0.5 + 1e-9)
    assert abs(before[1] - after[1]) < 1e-8 and abs(before[2] - after[2]) < 1e-7
    np.testing.assert_allclose(TimeWarp(base, 0.0).position(1.2), base.position(1.2))


def test_segment_distance() -> None:
    p0, p1 = np.zeros(3), np.array([1.0, 0, 0])
    pts = np.array([[0.5, 0.3, 0.4], [-1.0, 0, 0], [2.0, 0, 1.0]])
    np.testing.assert_allclose(segment_distance(pts, p0, p1), [0.5, 1.0, math.sqrt(2)])
    np.testing.assert_allclose(segment_distance(pts[:1], p0, p0), [math.sqrt(0.5**2 + 0.5**2)])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"period": 0.0}, "period"),
        ({"period": -1.0}, "period"),
        ({"semi_axes": (0.02, 0.0)}, "semi_axes"),
        ({"start": (np.nan, 0, 0)}, "start"),
        ({"minor_axis": (1, 1, 0)}, "orthogonal"),
        ({"major_axis": (0, 0, 0)}, "major_axis"),
    ],
)
def test_ellipse_rejects_bad_input(kwargs: dict, field: str) -> None:
    args = {
        "start": START,
        "semi_axes": (0.02, 0.01),
        "major_axis": (1, 0, 0),
        "minor_axis": (0, 1, 0),
        "period": 5.0,
    }
    with pytest.raises(InvalidInputError, match=field):
        Ellipse(**{**args, **kwargs})


def test_segment_and_warp_reject_bad_input() -> None:
    with pytest.raises(InvalidInputError, match="duration"):
        Segment(START, START, 0.0)
    with pytest.raises(InvalidInputError, match="ramp_time"):
        TimeWarp(paper_ellipse(), -0.1)
    with pytest.raises(InvalidInputError, match="Trajectory"):
        TimeWarp("not a trajectory", 0.1)  # type: ignore[arg-type]
