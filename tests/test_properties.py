"""Property-based tests: whatever the chain, limits, state and target, every command is safe.

Hypothesis draws random DH chains (3–8 joints, standard and modified, zero-length links allowed),
random limits (some joints unlimited, some with a jerk limit), admissible and inadmissible states
(outside the position limits, faster than ``v_max``), and task commands toward random targets:
reachable, unreachable (up to twice the reach), exactly at the base, along the weakest singular
direction of ``J``, and at singular poses (links aligned, ``θ_i ∈ {0, π}``). For
``QPController`` (weighted and strict, daqp and osqp, fast path) and ``DLSController`` each step
must give

* a finite command;
* inside the joint box (QP), which is never empty;
* with no bound active, the closed form (weighted: ``dls_step``; strict: its ``λ → 0`` limit),
  within the tolerance derived in :func:`weighted_tolerance` / :func:`strict_tolerance`.

Runs are derandomized (the same examples on every run) and the database is off, so CI and a
developer see the same cases; a failure prints the falsifying example and its reproduction blob,
and every example records its chain, state and command with ``note``.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from qpik import ControllerConfig, DLSController, QPController, StepStatus, dls_step
from qpik.bounds import braking_distance, jerk_stop_distance, joint_box
from qpik.robots import DHChain, JointLimits

EPS = np.finfo(float).eps
STRICT_REG = 1e-5  # ControllerConfig.strict_regularization default, ε [m]
OSQP_EPS = 1e-13  # qpik's osqp eps_abs = eps_rel (qpik.solvers.ACCURATE_OPTIONS)

#: examples per property (sized for the < 2 min budget of the robustness tests on 2 cores)
PROFILE = {
    "derandomize": True,
    "database": None,
    "print_blob": True,
    "deadline": None,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
}

# counters reported by test_zz_report_case_counts (pytest runs a file's tests in order)
CASES: dict[str, int] = {
    "examples": 0,
    "steps": 0,
    "equivalence_checked": 0,
    "strict_checked": 0,
    "fallback": 0,
    "unreachable": 0,
    "jerk_steps": 0,
}


# ------------------------------------------------------------------------------- strategies
def _length() -> st.SearchStrategy[float]:
    """A DH length [m]: often exactly zero (zero-length links), else up to 0.4 m."""
    return st.one_of(st.just(0.0), st.floats(-0.4, 0.4, allow_nan=False))


def _angle() -> st.SearchStrategy[float]:
    """A DH twist [rad]: the common values exactly, or any angle."""
    special = st.sampled_from([0.0, math.pi / 2, -math.pi / 2, math.pi])
    return st.one_of(special, st.floats(-math.pi, math.pi, allow_nan=False))


@st.composite
def chains(draw: st.DrawFn) -> DHChain:
    """A random revolute chain with random limits."""
    n = draw(st.integers(3, 8))
    convention = draw(st.sampled_from(["standard", "modified"]))
    rows = [
        (draw(_length()), draw(_length()), draw(_angle()), draw(st.floats(-math.pi, math.pi)))
        for _ in range(n)
    ]
    unlimited = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    q_min = np.array([draw(st.floats(-math.pi, 0.5)) for _ in range(n)])
    width = np.array([draw(st.floats(0.05, 2 * math.pi)) for _ in range(n)])
    q_max = q_min + width
    q_min = np.where(unlimited, -np.inf, q_min)
    q_max = np.where(unlimited, np.inf, q_max)
    v_max = [draw(st.floats(0.1, 5.0)) for _ in range(n)]  # [rad/s]
    a_max = [draw(st.floats(1.0, 50.0)) for _ in range(n)]  # [rad/s²]
    j_max = draw(st.one_of(st.none(), st.floats(100.0, 1e4)))  # [rad/s³]
    limits = JointLimits.create(n, q_min, q_max, v_max, a_max, j_max)
    return DHChain(rows, limits, convention=convention, name="hypothesis")


def _reach(chain: DHChain) -> float:
    return float(sum(math.hypot(r.a, r.d) for r in chain.rows)) + 1e-3


@st.composite
def states(draw: st.DrawFn, chain: DHChain) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """``(q, v_prev, a_prev, kind)``: admissible, outside the limits, too fast, or singular."""
    lim = chain.limits
    n = chain.n
    kind = draw(st.sampled_from(["inside", "outside", "too_fast", "singular"]))
    lo = np.maximum(lim.q_min, -math.pi)
    hi = np.minimum(lim.q_max, math.pi)
    u01 = np.array([draw(st.floats(0.0, 1.0)) for _ in range(n)])
    q = lo + u01 * (hi - lo)
    if kind == "outside":  # some joints up to 0.5 rad beyond a limit
        beyond = np.array([draw(st.floats(1e-9, 0.5)) for _ in range(n)])
        side = np.array([draw(st.sampled_from([-1, 0, 1])) for _ in range(n)])
        q = np.where(side > 0, hi + beyond, np.where(side < 0, lo - beyond, q))
    if kind == "singular":  # align the links: θ_i = q_i + offset_i ∈ {0, π}
        flips = np.array([draw(st.sampled_from([0.0, math.pi])) for _ in range(n)])
        offsets = np.array([r.offset for r in chain.rows])
        q = np.where(draw(st.booleans()), -offsets, -offsets + flips)
    speed = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(n)])
    v_prev = speed * lim.v_max
    if kind == "too_fast":
        v_prev = speed * lim.v_max * draw(st.floats(1.0, 3.0)) + np.sign(speed) * 1e-6
    a_prev = np.array([draw(st.floats(-1.2, 1.2)) for _ in range(n)]) * lim.a_max
    return q, v_prev, a_prev, kind


@st.composite
def commands(draw: st.DrawFn, chain: DHChain, q: np.ndarray) -> tuple[np.ndarray, str]:
    """A task velocity ``u`` [m/s] = ``K (x_d − x)`` toward a random target, or special cases."""
    kind = draw(st.sampled_from(["target", "far", "base", "weakest", "zero"]))
    x, J = chain.position_and_jacobian(q)
    gain = draw(st.floats(1.0, 50.0))  # K [1/s]
    reach = _reach(chain)
    base = chain.base[:3, 3]
    direction = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(3)])
    direction = direction / max(np.linalg.norm(direction), 1e-9)
    if kind == "target":
        target = base + direction * draw(st.floats(0.0, 1.0)) * reach
    elif kind == "far":  # beyond the reach: unreachable
        target = base + direction * draw(st.floats(1.01, 2.0)) * reach
    elif kind == "base":
        target = base.copy()
    elif kind == "weakest":  # along J's weakest left-singular direction (0 at a singularity)
        target = x + np.linalg.svd(J)[0][:, -1] * draw(st.floats(-0.2, 0.2))
    else:
        target = x.copy()
    return gain * (target - x), kind


# ------------------------------------------------------------------------------- tolerances
def weighted_tolerance(J: np.ndarray, lam: float, u: np.ndarray, z: np.ndarray, solver: str):
    """Bound on ``max|v_qp − v_dls|`` [rad/s] when no bound is active (weighted form).

    Both solve ``P v = r``, ``P = JᵀJ + λ²I``, ``r = Jᵀu + λ²z``; qpik hands the solver the
    scaled ``P/κ, −r/κ`` (``κ = ‖J‖_F² + λ²``). With ``‖v‖ ≤ ‖r‖/λ²`` and ``cond(P) =
    (σ_max² + λ²)/λ²``:

    * rounding: forming ``r`` sums terms of size ``‖J‖_F‖u‖ + λ²‖z‖`` that may cancel (a
      target straight along ``J``'s null direction gives ``r = 0``), and a backward-stable
      solve errs by ``cond(P) ε ‖v‖``; together ``≲ c n ε (cond(P) ‖v‖ + (‖J‖_F‖u‖ +
      λ²‖z‖)/λ² + ‖u‖/(2λ) + ‖z‖)`` (``c = 100``, a safety factor for the constants of
      those bounds; the last term, the largest step of the problem, covers ``J = 0``);
    * osqp stops at a stationarity residual ``‖(P v − r)/κ‖∞ ≤ δ = ε_abs + ε_rel·max(...)``
      (box multipliers of inactive bounds are exactly 0 in ADMM); the error is then
      ``≤ ‖(P/κ)⁻¹‖₂ √n δ = κ √n δ / λ²``. daqp solves the free system directly: no such term.
    """
    n = J.shape[1]
    sigma = np.linalg.svd(J, compute_uv=False)
    cond = (sigma.max() ** 2 + lam**2) / lam**2
    rhs = J.T @ u + lam**2 * z
    v_norm = np.linalg.norm(rhs) / lam**2
    terms = (np.linalg.norm(J) * np.linalg.norm(u) + lam**2 * np.linalg.norm(z)) / lam**2
    # the largest step this problem can produce, ‖u‖/(2λ) + ‖z‖ (‖(JᵀJ + λ²I)⁻¹Jᵀ‖ ≤ 1/(2λ)),
    # sets the rounding floor when J vanishes (then the first two terms are 0)
    scale = np.linalg.norm(u) / (2.0 * lam) + np.linalg.norm(z)
    tol = 100.0 * n * EPS * (cond * v_norm + terms + scale) + 1e-300  # (+ an underflow floor)
    if solver == "osqp":
        kappa = float(np.sum(J * J) + lam**2)
        scale = max(np.linalg.norm(rhs, np.inf) / kappa, 1.0)
        tol += kappa * math.sqrt(n) * OSQP_EPS * (1.0 + scale) / lam**2
    return tol


def strict_tolerance(J: np.ndarray, u: np.ndarray, v_ref: np.ndarray, solver: str):
    """Bound on ``max|v_strict − v_ref|``, ``v_ref = J⁺u + (I − J⁺J) z`` (no bound active).

    With ``σ_min`` the smallest singular value of a full-row-rank ``J``:

    * stage 1 minimises ``½‖Jv − u‖² + ½ε²‖v‖²``: its task velocity falls short of ``u`` by
      ``ε²/(σ_min² + ε²) ‖u‖``; stage 2 keeps it, so ``v`` moves by ``≤ ε²‖u‖/σ_min³``;
    * stage 2 keeps ``|J v − J v₁| ≤ δ = 10⁻⁹(1 + ‖u‖)`` per row: ``≤ √3 δ / σ_min``;
    * rounding in stage 1 (``cond = σ_max²/ε²`` in the null-space directions, which stage 2
      re-solves; in the range directions the conditioning is ``(σ_max/σ_min)²``):
      ``100 n ε_mach (σ_max/σ_min)² ‖v_ref‖ σ_max/σ_min``.
    * osqp (stage 1): the stationarity residual ``δ_s = 2·10⁻¹³(1 + ‖c‖)`` of the scaled problem
      moves the range-space part by ``κ δ_s / σ_min²`` and hence ``J v₁`` by that times
      ``σ_max``, which stage 2 maps back through ``J⁺``: ``κ δ_s σ_max / σ_min³``.
    """
    n = J.shape[1]
    sigma = np.linalg.svd(J, compute_uv=False)
    smin, smax = sigma.min(), sigma.max()
    nu = float(np.linalg.norm(u))
    delta = 1e-9 * (1.0 + nu)
    tol = STRICT_REG**2 * nu / smin**3 + math.sqrt(3.0) * delta / smin
    tol += 100.0 * n * EPS * (smax / smin) ** 3 * max(float(np.linalg.norm(v_ref)), 1e-12)
    if solver == "osqp":
        kappa = float(np.sum(J * J) + STRICT_REG**2)
        ds = 2.0 * OSQP_EPS * (1.0 + np.linalg.norm(J.T @ u, np.inf) / kappa)
        tol += kappa * ds * smax / smin**3
    return 10.0 * tol  # one decade of margin over the sum of the bounds


# ------------------------------------------------------------------------------- properties
QP_VARIANTS = [("daqp", "weighted"), ("daqp", "strict"), ("osqp", "weighted"), ("osqp", "strict")]


def _check_step(res, box, n: int, where: str) -> None:  # type: ignore[no-untyped-def]
    assert res.v.shape == (n,), where
    assert np.all(np.isfinite(res.v)), f"{where}: non-finite command {res.v}"
    assert np.all(box.lo <= box.hi), f"{where}: empty box {box.lo} > {box.hi}"
    assert np.all(res.v >= box.lo) and np.all(res.v <= box.hi), (
        f"{where}: v={res.v} outside [{box.lo}, {box.hi}] ({res.status}, {res.message})"
    )
    assert isinstance(res.status, StepStatus)
    if res.status is StepStatus.FALLBACK:
        assert res.message, where
        CASES["fallback"] += 1
    CASES["unreachable"] += bool(res.unreachable)
    CASES["steps"] += 1


@settings(max_examples=300, **PROFILE)
@given(data=st.data())
def test_every_step_is_finite_inside_a_nonempty_box_and_matches_the_closed_form(data) -> None:  # type: ignore[no-untyped-def]
    chain = data.draw(chains(), "chain")
    q, v_prev, a_prev, state_kind = data.draw(states(chain), "state")
    u, cmd_kind = data.draw(commands(chain, q), "command")
    lam = data.draw(st.sampled_from([0.0, 1e-3, 1e-2, 5e-2]), "damping [m]")
    k_ns = data.draw(st.sampled_from([0.0, 10.0, 300.0]), "nullspace gain")
    use_jerk = data.draw(st.booleans(), "use_jerk")
    centre = data.draw(st.sampled_from(["no", "weighted", "weighted", "strict"]), "centre on")
    dt = 1e-3  # [s]
    _x, J, w, grad = chain.kinematics(q)
    z = k_ns * grad
    if centre != "no" and state_kind != "outside":
        # Scale the command and start the box around the closed-form step (weighted, or the
        # strict form's λ → 0 limit), so that often no bound is active: v is affine in (u, z).
        with np.errstate(all="ignore"):  # pinv of a subnormal J may overflow: then skip
            if centre == "weighted":
                ref = dls_step(J, u, max(lam, 1e-3), z)
            else:
                pinv = np.linalg.pinv(J)
                ref = pinv @ u + (np.eye(chain.n) - pinv @ J) @ z
            big = float(np.max(np.abs(ref) / chain.limits.v_max))
        if np.isfinite(big):
            alpha = min(1.0, 0.5 / big) if big > 0 else 1.0
            u, z = alpha * u, alpha * z
            v_prev, a_prev = alpha * ref, np.zeros(chain.n)
    note(f"rows={[tuple(round(v, 6) for v in (r.d, r.a, r.alpha, r.offset)) for r in chain.rows]}")
    note(f"convention={chain.convention} q={q!r} v_prev={v_prev!r} u={u!r} w={w:.3e}")
    CASES["examples"] += 1
    assert np.all(np.isfinite(grad)) and math.isfinite(w), "kinematics not finite"
    limits_box = joint_box(q, v_prev, dt, chain.limits, a_prev, use_jerk)
    assert np.all(limits_box.lo <= limits_box.hi)

    for solver, priority in QP_VARIANTS:
        cfg = ControllerConfig(
            solver=solver, priority=priority, damping=lam, dt=dt, use_jerk=use_jerk
        )
        res = QPController(chain, cfg).step(q, v_prev, u, z, a_prev=a_prev)
        where = f"{solver}/{priority} λ={lam}"
        _check_step(res, res.box, chain.n, where)
        np.testing.assert_array_equal(res.box.lo, limits_box.lo)
        inside = bool(np.all(res.box.lo < res.v) and np.all(res.v < res.box.hi))
        if priority == "weighted" and lam > 0.0:
            ref = dls_step(J, u, lam, z)
            if np.all(res.box.lo < ref) and np.all(ref < res.box.hi):
                tol = weighted_tolerance(J, lam, u, z, solver)
                err = float(np.max(np.abs(res.v - ref)))
                note(f"{where}: |v - v_dls| = {err:.3e} <= {tol:.3e}?")
                assert err <= tol, f"{where}: {err:.3e} > {tol:.3e} ({res.status})"
                CASES["equivalence_checked"] += 1
        if priority == "strict" and inside and res.status is not StepStatus.FALLBACK:
            sigma = np.linalg.svd(J, compute_uv=False)
            # full rank, cond(J) < 100, and not at subnormal scale (where pinv overflows)
            if sigma.min() > 1e-2 * sigma.max() and sigma.max() > 1e-100:
                pinv = np.linalg.pinv(J)
                ref = pinv @ u + (np.eye(chain.n) - pinv @ J) @ z
                if np.all(res.box.lo < ref) and np.all(ref < res.box.hi):
                    tol = strict_tolerance(J, u, ref, solver)
                    err = float(np.max(np.abs(res.v - ref)))
                    note(f"{where}: |v - v_pinv| = {err:.3e} <= {tol:.3e}?")
                    assert err <= tol, f"{where}: {err:.3e} > {tol:.3e}"
                    CASES["strict_checked"] += 1

    res = DLSController(chain, ControllerConfig(damping=lam, dt=dt)).step(q, v_prev, u, z)
    assert np.all(np.isfinite(res.v)), f"DLS λ={lam}: non-finite {res.v}"
    if lam > 0.0:  # the same linear system, solved by another code path: rounding only
        tol = weighted_tolerance(J, lam, u, z, "daqp")
        # rounding is relative: a few ulps of |v| on top of the absolute tolerance (which
        # underflows when every input is subnormal)
        np.testing.assert_allclose(res.v, dls_step(J, u, lam, z), rtol=1e-13, atol=tol)
    CASES["steps"] += 1
    note(f"kinds: state={state_kind} command={cmd_kind}")


@st.composite
def viable_states(draw: st.DrawFn, chain: DHChain) -> tuple[np.ndarray, np.ndarray]:
    """A state from which the limits can be kept: inside, ``|v| ≤ v_max``, able to brake."""
    lim = chain.limits
    q, v, _a, _kind = draw(states(chain).filter(lambda s: s[3] == "inside"))
    # some joints start within 0.02 rad of a limit, where the braking bounds bind
    near = np.array([draw(st.sampled_from([-1, 0, 0, 1])) for _ in range(chain.n)])
    gap = np.array([draw(st.floats(0.0, 0.02)) for _ in range(chain.n)])
    q = np.where((near > 0) & np.isfinite(lim.q_max), lim.q_max - gap, q)
    q = np.where((near < 0) & np.isfinite(lim.q_min), lim.q_min + gap, q)
    q = np.clip(q, lim.q_min, lim.q_max)
    v = np.clip(v, -lim.v_max, lim.v_max)
    room = np.where(v > 0, lim.q_max - q, q - lim.q_min)
    # shrink the speed until the sampled braking distance D(|v|) fits in the room left
    for _ in range(60):
        bad = braking_distance(np.abs(v), lim.a_max, 1e-3) > room
        if not bad.any():
            break
        v = np.where(bad, 0.5 * v, v)
    v = np.where(braking_distance(np.abs(v), lim.a_max, 1e-3) > room, 0.0, v)
    return q, v


@settings(max_examples=50, **PROFILE)
@given(data=st.data())
def test_closed_loop_from_a_viable_state_never_leaves_the_limits(data) -> None:  # type: ignore[no-untyped-def]
    chain = data.draw(chains(), "chain")
    q, v = data.draw(viable_states(chain), "viable state")
    solver, priority = data.draw(st.sampled_from(QP_VARIANTS), "solver, priority")
    lim = chain.limits
    # The jerk bound is recursively feasible from rest when the stop's tail fits (bounds.py):
    # D_j(a_max) < v_max and a range wider than the stop's backward drift. Then no step may
    # relax it; otherwise it is best effort and only the other limits are asserted.
    use_jerk = data.draw(st.booleans(), "use_jerk")
    if use_jerk:  # a jerk limit a_max²/v_max · [2, 50] [rad/s³]: mostly inside the assumption
        factor = data.draw(st.floats(2.0, 50.0), "j_max / (a_max² / v_max)")
        chain = chain.with_limits(lim.with_overrides(j_max=factor * lim.a_max**2 / lim.v_max))
        lim = chain.limits
    jerk_exact = use_jerk and bool(
        np.all(braking_distance(lim.a_max, lim.j_max, 1e-3) < 0.5 * lim.v_max)
        and np.all(lim.q_max - lim.q_min > 0.1)
    )
    if use_jerk:
        v = np.zeros(chain.n)  # from rest (a state with v ≠ 0 may not be jerk-viable)
    target = chain.base[:3, 3] + np.array(
        data.draw(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3), "target dir")
    ) * 1.5 * _reach(chain)
    z = np.array(data.draw(st.lists(st.floats(-3, 3), min_size=chain.n, max_size=chain.n)))
    dt = 1e-3
    cfg = ControllerConfig(solver=solver, priority=priority, damping=1e-2, dt=dt, use_jerk=use_jerk)
    ctrl = QPController(chain, cfg)
    note(f"rows={chain.rows} q0={q!r} v0={v!r} target={target!r} jerk_exact={jerk_exact}")
    CASES["examples"] += 1
    a = np.zeros(chain.n)
    for k in range(60):
        res = ctrl.step(q, v, 20.0 * (target - chain.position(q)), z, a_prev=a)
        _check_step(res, res.box, chain.n, f"step {k} {solver}/{priority}")
        # velocity and acceleration bounds, up to the rounding of v ± a dt
        assert np.all(np.abs(res.v) <= lim.v_max * (1 + 1e-12)), (k, res.v)
        assert np.all(np.abs(res.v - v) <= lim.a_max * dt * (1 + 1e-9) + 1e-15), (k, res.v - v)
        a_new = (res.v - v) / dt
        if jerk_exact:
            assert not res.box.jerk_relaxed.any(), (k, res.box.jerk_relaxed)
            # |Δa| ≤ j_max dt up to the rounding of v_prev + (a ± j dt) dt, divided by dt, and,
            # for a joint held at a position limit (v = (q_lim − q)/dt), the rounding of q
            # divided by dt twice
            slack = (
                1e-9 * lim.j_max * dt
                + 8 * EPS * np.maximum(1.0, np.abs(v)) / dt
                + 8 * EPS * np.maximum(1.0, np.abs(q)) / dt**2
            )
            assert np.all(np.abs(a_new - a) <= lim.j_max * dt + slack), (k, a_new - a)
            CASES["jerk_steps"] += 1
        v, a = res.v, a_new
        q = q + v * dt
        # position: exact sampled braking, up to the rounding of q + v dt (≈ ε |q|)
        slack = 1e-12 * np.maximum(1.0, np.abs(q))
        assert np.all(q <= lim.q_max + slack) and np.all(q >= lim.q_min - slack), (k, q)


def _simulated_jerk_stop(v: float, a: float, a_max: float, j_max: float, dt: float) -> float:
    """The stop of ``qpik.bounds.jerk_stop_distance`` step by step (the reference)."""
    dist = max(v, 0.0) * dt
    while True:
        a = max(a - j_max * dt, -a_max)
        v += a * dt
        if v <= 0.0 and a <= 0.0:
            return dist
        dist += max(v, 0.0) * dt


@settings(max_examples=300, **PROFILE)
@given(
    v=st.one_of(st.floats(-0.5, 3.0), st.floats(-1e-3, 1e-3)),  # [rad/s]
    a_share=st.floats(-1.0, 1.0),
    a_max=st.floats(1.0, 50.0),  # [rad/s²]
    j_max=st.floats(100.0, 1e4),  # [rad/s³]
)
def test_jerk_stop_distance_is_the_simulated_stop(v, a_share, a_max, j_max) -> None:  # type: ignore[no-untyped-def]
    a = a_share * a_max
    ref = _simulated_jerk_stop(v, a, a_max, j_max, 1e-3)
    got = jerk_stop_distance(
        np.array([v]), np.array([a]), np.array([a_max]), np.array([j_max]), 1e-3
    )
    # closed form vs a sum of up to ~10⁴ terms: rounding of the sums, relative 1e-10
    assert abs(got[0] - ref) <= 1e-10 * max(ref, 1e-9)


def test_zz_report_case_counts() -> None:
    """Print how many random cases the properties above tried (shown with ``pytest -s``)."""
    print(f"\nproperty-based cases: {CASES}")
    # The properties were exercised, not vacuous (only meaningful when the file runs whole).
    # Hypothesis mixes literals of the loaded modules into its floats, so the examples (not
    # their number) depend on which test files run in the same session: 36–124 weighted and
    # 30–40 strict comparisons were seen; the thresholds only catch a vacuous run.
    if CASES["examples"]:
        assert CASES["equivalence_checked"] > 20
        assert CASES["strict_checked"] > 5
