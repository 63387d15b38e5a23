"""Shared fixtures and helpers of the test suite (add, don't rewrite)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from qpik.robots import BUILTIN, CONVENTIONS, DHChain, JointLimits

BUILTIN_ARMS = sorted(BUILTIN)  # ["panda", "paper_arm", "ur5"]


@pytest.fixture(params=BUILTIN_ARMS)
def builtin_arm(request: pytest.FixtureRequest) -> DHChain:
    """Each built-in arm (``paper_arm``, ``ur5``, ``panda``) with its default limits."""
    return BUILTIN[request.param]()


def random_q(chain: DHChain, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
    """A uniform random configuration (n,) [rad] inside the position limits.

    Each joint is drawn from ``[q_min + margin, q_max - margin]`` intersected with ``[-π, π]``
    (so unlimited joints still give bounded angles).
    """
    lo = np.maximum(chain.limits.q_min + margin, -np.pi)
    hi = np.minimum(chain.limits.q_max - margin, np.pi)
    return rng.uniform(lo, hi)


def central_difference(f: Callable[[np.ndarray], object], x: np.ndarray, h: float) -> np.ndarray:
    """Central-difference derivative of ``f`` at ``x``, stacked as ``D[i] = ∂f/∂x_i``.

    ``D[i] = (f(x + h e_i) - f(x - h e_i)) / (2 h)``, shape ``(len(x), *np.shape(f(x)))``. Its
    error per entry is about ``h²/6 · |f'''| + ε |f| / h`` (truncation plus rounding, ``ε``
    the machine epsilon), smallest near ``h = (3 ε |f| / |f'''|)^(1/3)``, i.e. ~1e-5 when
    ``f`` and its derivatives have the same scale.
    """
    x = np.asarray(x, dtype=float)
    out = []
    for i in range(x.shape[0]):
        e = np.zeros_like(x)
        e[i] = h
        plus, minus = np.asarray(f(x + e), dtype=float), np.asarray(f(x - e), dtype=float)
        out.append((plus - minus) / (2 * h))
    return np.array(out)


def reach(chain: DHChain) -> float:
    """Summed link lengths ``Σ(|a_i| + |d_i|) + |tool translation|`` [m]: a length scale."""
    links = sum(abs(r.a) + abs(r.d) for r in chain.rows)
    return float(links + np.linalg.norm(chain.tool[:3, 3]))


def offset_chain(convention: str) -> DHChain:
    """A 5-joint test chain in ``convention`` that exercises every DH feature.

    Nonzero offsets on every joint, a zero-length link (row 2: ``d = a = 0``), a rotated and
    translated base and tool, and an unlimited joint (joint 3, ``±inf``).
    """
    rows = [
        (0.10, 0.00, 0.3, 0.2),  # (d [m], a [m], alpha [rad], offset [rad])
        (0.00, 0.00, -np.pi / 2, -0.4),  # zero-length link
        (0.05, 0.20, np.pi / 2, 1.0),
        (0.00, 0.15, 0.0, -0.7),
        (0.03, 0.08, -1.1, 0.5),
    ]
    inf = np.inf
    limits = JointLimits.create(
        5, [-2.0, -2.5, -inf, -1.5, -3.0], [2.0, 2.5, inf, 1.0, 3.0], 1.0, 10.0
    )
    return DHChain(
        rows,
        limits,
        convention=convention,
        base=_pose(0.4, [0.1, -0.2, 0.3], [0.3, -0.5, 0.8]),
        tool=_pose(-1.2, [0.6, 0.0, 0.8], [0.01, 0.02, 0.05]),
        name=f"offset_{convention}",
    )


def _pose(angle: float, axis: list[float], pos: list[float]) -> np.ndarray:
    """Homogeneous transform: rotation ``angle`` [rad] about ``axis`` (Rodrigues), then ``pos``."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    t = np.eye(4)
    t[:3, :3] = np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx
    t[:3, 3] = pos
    return t


@pytest.fixture(params=CONVENTIONS)
def custom_chain(request: pytest.FixtureRequest) -> DHChain:
    """:func:`offset_chain` in the standard and in the modified convention."""
    return offset_chain(request.param)


# ----------------------------------------------------------------- scenarios and simulation logs
# One run of the packaged default scenario is ~5 s; the session fixtures below run each variant
# once for every test file that needs it (cold start, simulate, metrics).


@pytest.fixture(scope="session")
def default_scenario():  # type: ignore[no-untyped-def]
    """The packaged default scenario (paper arm, ellipse, motion cold start, σ = 0.5 mm)."""
    from qpik.sim.scenario import load_scenario

    return load_scenario()


@pytest.fixture(scope="session")
def default_log_noiseless(default_scenario):  # type: ignore[no-untyped-def]
    """``qpik`` on the default scenario without sensor noise (``noise_std = 0``)."""
    from qpik.sim.simulate import simulate

    return simulate(default_scenario.replace(plant={"noise_std": 0.0}))


@pytest.fixture(scope="session")
def default_log(default_scenario):  # type: ignore[no-untyped-def]
    """``qpik`` on the default scenario as shipped (with sensor noise, seed 0)."""
    from qpik.sim.simulate import simulate

    return simulate(default_scenario)


def short_scenario(**tables: object):  # type: ignore[no-untyped-def]
    """The default scenario with a short tracking phase (0.3 s) and some tables updated."""
    from qpik.sim.scenario import load_scenario

    tracking = {"duration": 0.3, **dict(tables.pop("tracking", {}))}  # type: ignore[arg-type]
    return load_scenario().replace(tracking=tracking, **tables)


def commanded_log(robot: DHChain, v: np.ndarray, dt: float):  # type: ignore[no-untyped-def]
    """A :class:`~qpik.sim.log.SimLog` whose commanded and actual positions both integrate the
    velocities ``v`` (N, n) [rad/s] from ``q = 0`` at period ``dt`` [s]; EE = ``x(q)``."""
    from qpik.sim.log import Phase, SimLog

    n_steps, n = v.shape
    q = np.vstack([np.zeros(n), np.cumsum(v, axis=0) * dt])
    x = np.array([robot.position(qi) for qi in q])
    return SimLog(
        method="synthetic",
        dt=dt,
        t=np.arange(n_steps + 1) * dt,
        q_cmd=q,
        q_act=q,
        v_cmd=v,
        x_act=x,
        x_meas=x,
        x_est=x,
        x_ref=x,
        x_target=x.copy(),
        w=np.zeros(n_steps + 1),
        phase=np.full(n_steps + 1, Phase.TRACKING, dtype=np.int8),
        status=np.array(["ok"] * n_steps),
        scale=np.ones(n_steps),
        compute_time=np.full(n_steps, 1e-4),
        x_home=x[0],
        x_start=x[0],
        handover_index=0,
    )


def joint_limit_violations(
    q: np.ndarray, v: np.ndarray, limits: JointLimits, dt: float, *, rel: float = 1e-9
) -> dict[str, int]:
    """Samples over each joint limit of an executed motion (an independent checker).

    ``q`` (N+1, n) joint positions [rad], ``v`` (N, n) the command held over each step
    [rad/s], from rest (``v_{-1} = 0``, ``a_{-1} = 0``). Acceleration ``a_k = (v_k − v_{k-1})/dt``
    and jerk ``(a_k − a_{k-1})/dt`` by finite differences. A sample counts as over when it
    exceeds the limit by more than ``rel`` of it (rounding of ``v_prev ± a_max dt``), positions
    by more than 1e-9 rad. Jerk is counted only when ``limits.j_max`` is set.
    """
    v_ext = np.vstack([np.zeros((1, v.shape[1])), v])
    a = np.diff(v_ext, axis=0) / dt
    a_ext = np.vstack([np.zeros((1, v.shape[1])), a])
    jerk = np.diff(a_ext, axis=0) / dt
    counts = {
        "position": int(np.sum((q < limits.q_min - 1e-9) | (q > limits.q_max + 1e-9))),
        "velocity": int(np.sum(np.abs(v) > limits.v_max * (1 + rel))),
        "acceleration": int(np.sum(np.abs(a) > limits.a_max * (1 + rel))),
    }
    if limits.j_max is not None:
        counts["jerk"] = int(np.sum(np.abs(jerk) > limits.j_max * (1 + rel)))
    return counts


def panda_urdf() -> Path:
    """The Panda URDF shipped in the example-robot-data package (``panda_description``)."""
    from importlib import metadata

    files = metadata.files("example-robot-data") or []
    found = [f for f in files if str(f).endswith("panda_description/urdf/panda.urdf")]
    assert found, "example-robot-data ships panda_description/urdf/panda.urdf"
    return Path(str(found[0].locate()))


def assert_meet_relaxed_rows(rows: object, results: list, tol: float = 1e-5) -> None:
    """Two steps of the same relaxed QP, solved by one daqp workspace and called empty by the
    other (a sliver of width ``τ/‖G_i‖`` around the phase-1 point; their warm starts differ):
    each answer is inside its box, with the same relaxation, and meets the rows ``rows``
    (``LimitRows``) as relaxed."""
    first = results[0]
    for r in results:
        assert r.box.contains(r.v) and r.relaxation == pytest.approx(first.relaxation)
        assert np.all(rows.G @ r.v <= rows.h + r.relaxation + tol)
