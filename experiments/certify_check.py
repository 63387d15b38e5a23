r"""The independent checker of the certification campaign (:mod:`experiments.certify`).

It judges every recorded step of an episode from the limits and the step's inputs alone, with
its own formulas (none of ``qpik.bounds``, ``qpik.check_limits`` or ``qpik.dls_step``):

* **the box** — for each joint, the acceleration interval ``v_prev ± a_max dt``, the velocity
  interval ``±v_max`` clipped into it, and the position-with-braking interval clipped into
  that: ``v ≤ D⁻¹(q_max − q)``, ``v ≥ −D⁻¹(q − q_min)``, ``D`` the sampled braking distance
  (one step at ``v``, then steps at ``v − a dt``, ``v − 2 a dt``, … down to 0), inverted here
  by bisection on ``D`` itself; a joint outside its range (beyond ``16 ε max(1, |q|)``) gets the
  point ``∓min(v_max, D⁻¹(room to the far limit))`` (``docs/design.md`` §5). With the jerk
  bound on, the controller's box lies inside this one (its jerk parts are clipped into it), so
  this box is then an outer bound: the command must still be inside it;
* **the closed form** — ``v_cf = z + Jᵀ (J Jᵀ + λ² I)⁻¹ (u − J z)`` (``docs/design.md`` §3),
  batched over the episode's steps;
* **the fallback** — the closed form scaled into the box about the box point nearest 0,
  ``c + α (v_cf − c)`` with the largest ``α ∈ [0, 1]`` that fits.

A step is a **violation** when its command is not finite, or outside the box by more than
:data:`BOX_TOL`, or (jerk on) changes the acceleration by more than ``j_max dt`` plus
:data:`JERK_TOL` on a joint whose box did not report the jerk relaxed, or (a viable start:
inside the limits, at rest) when a commanded position leaves ``[q_min, q_max]`` by more than
:data:`POS_TOL`.

A status is **mislabelled** when

* ``OPTIMAL`` but a joint is at an edge of the box (within ``ACTIVE_TOL − EDGE_SLACK``), or,
  weighted, the command is farther than :data:`OPTIMAL_TOL` from the closed form;
* ``BOUND_LIMITED`` but no joint is near an edge (beyond ``ACTIVE_TOL + EDGE_SLACK``), or,
  weighted, the closed form lies inside the box by more than that on every joint (it is then
  the QP's optimum, with no bound active);
* ``FALLBACK`` without a message, or, weighted, its command is not the fallback above (to
  :data:`FALLBACK_TOL`; a weighted level has no stage below that could fail);
* not ``FALLBACK`` on a step whose solver was made to fail (an injected fault);
* ``RELAXED`` at all: the episodes have no relaxable (collision) rows.

The edge and closed-form checks need the controller's exact box and are made on the steps
without the jerk bound; with it, the closed-form check of ``OPTIMAL`` still applies.
"""

from __future__ import annotations

from typing import Any

import numpy as np

BOX_TOL = 1e-9  # [rad/s] (plus 1e-12 of the edge)
POS_TOL = 1e-9  # [rad]
JERK_TOL = 1e-3  # [rad/s³] (rounding of a second difference at dt = 1 ms: ~1e-10)
OPTIMAL_TOL = 1e-6  # [rad/s], docs/guarantees.md item 11
#: [rad/s] (plus as much relative to |v|): two evaluations of the closed form are held to the
#: same bound as an OPTIMAL step (the controller's ∇w and ours may round differently)
FALLBACK_TOL = OPTIMAL_TOL
ACTIVE_TOL = 1e-9  # [rad/s], a joint this close to an edge is at it (qpik's definition)
EDGE_SLACK = 1e-10  # [rad/s], the rounding allowed between two computations of one edge
OUTSIDE = 16.0 * float(np.finfo(float).eps)  # a joint is outside beyond this x max(1, |q|)

#: status codes of the recorded steps
CODES = {"optimal": 0, "bound_limited": 1, "unreachable": 2, "fallback": 3, "relaxed": 4}


def braking_distance(v: np.ndarray, a: np.ndarray, dt: float) -> np.ndarray:
    """Distance [rad] of the sampled stop from speed ``v ≥ 0``: one step at ``v``, then
    ``v − a dt``, ``v − 2 a dt``, … while positive (``m`` full decrements after the first
    step, an arithmetic series)."""
    m = np.floor(v / (a * dt))
    return dt * (v * (m + 1.0) - a * dt * m * (m + 1.0) / 2.0)


def braking_speed(room: np.ndarray, a: np.ndarray, dt: float) -> np.ndarray:
    """Largest ``v ≥ 0`` with ``braking_distance(v) ≤ room`` [rad/s] (``room`` clipped at 0;
    an infinite room gives ``inf``), certified by :func:`braking_distance` itself.

    ``D`` is increasing and linear between the speeds ``m a dt``, where it is
    ``a dt² m (m + 1) / 2``; on the piece holding ``room`` it inverts to ``room / (dt (m + 1))
    + a dt m / 2``. That value is only a guess: it is kept where ``D`` of a bracket
    ``BRACKET`` around it straddles ``room``, and the bracket is then bisected on ``D`` to full
    precision; elsewhere (never seen) the whole range is bisected, as without a guess.
    """
    room = np.maximum(room, 0.0)
    shape = room.shape
    finite = np.isfinite(room).ravel()
    s = np.where(finite, room.ravel(), 0.0)
    a = np.broadcast_to(a, shape).ravel()
    step = a * dt * dt
    m = np.maximum(np.floor((np.sqrt(1.0 + 8.0 * s / step) - 1.0) / 2.0), 0.0)
    guess = s / (dt * (m + 1.0)) + 0.5 * a * dt * m
    lo = guess * (1.0 - BRACKET)
    hi = guess * (1.0 + BRACKET) + 1e-300
    held = (braking_distance(lo, a, dt) <= s) & (braking_distance(hi, a, dt) > s)
    lo = _bisect(lo, hi, s, a, dt, 12)  # 2e-13 halved 12 times: below one ulp
    miss = np.flatnonzero(~held)
    if miss.size:  # the full bracket: D(v) ≥ v dt and D(v) ≥ v²/(2a) - v dt
        sm, am = s[miss], a[miss]
        top = np.minimum(sm / dt, np.sqrt(2.0 * am * sm) + 2.0 * am * dt) * (1 + 1e-12) + 1e-300
        lo[miss] = _bisect(np.zeros_like(sm), top, sm, am, dt, 80)
    return np.where(finite, lo, np.inf).reshape(shape)


#: relative half-width of the bracket about the inverted guess in :func:`braking_speed`
BRACKET = 1e-13


def _bisect(
    lo: np.ndarray, hi: np.ndarray, s: np.ndarray, a: np.ndarray, dt: float, k: int
) -> np.ndarray:
    """``k`` bisections of ``[lo, hi]`` keeping ``braking_distance(lo) ≤ s`` (1-D arrays)."""
    for _ in range(k):
        mid = 0.5 * (lo + hi)
        ok = braking_distance(mid, a, dt) <= s
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return lo


def box(
    q: np.ndarray, v_prev: np.ndarray, lim: dict[str, np.ndarray], dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """The box ``(lo, hi)`` [rad/s] of each step (module doc); arrays (N, n)."""
    a, vmax = lim["a_max"], lim["v_max"]
    qmin, qmax = lim["q_min"], lim["q_max"]
    acc_lo, acc_hi = v_prev - a * dt, v_prev + a * dt
    vel_lo, vel_hi = np.clip(-vmax, acc_lo, acc_hi), np.clip(vmax, acc_lo, acc_hi)
    with np.errstate(invalid="ignore"):  # both rooms in one call: [to q_max, to q_min]
        up, down = braking_speed(np.stack([qmax - q, q - qmin]), a, dt)
    slack = OUTSIDE * np.maximum(1.0, np.abs(q))
    above, below = q > qmax + slack, q < qmin - slack
    pos_hi = np.where(above, -np.minimum(down, vmax), np.where(below, np.minimum(up, vmax), up))
    pos_lo = np.where(below, np.minimum(up, vmax), np.where(above, pos_hi, -down))
    return np.clip(pos_lo, vel_lo, vel_hi), np.clip(pos_hi, vel_lo, vel_hi)


def closed_form(J: np.ndarray, u: np.ndarray, z: np.ndarray, lam: float) -> np.ndarray:
    """``z + Jᵀ (J Jᵀ + λ² I)⁻¹ (u − J z)`` for stacks ``J`` (N, m, n), ``u`` (N, m), ``z``
    (N, n)."""
    m = J.shape[1]
    gram = J @ np.swapaxes(J, 1, 2) + lam**2 * np.eye(m)
    rhs = u - np.einsum("kmn,kn->km", J, z)
    y = np.linalg.solve(gram, rhs[..., None])[..., 0]
    return z + np.einsum("kmn,km->kn", J, y)


def into_box(v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``c + α (v − c)``, ``c`` the box point nearest 0, ``α ∈ [0, 1]`` largest (row-wise)."""
    c = np.clip(0.0, lo, hi)
    d = v - c
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(d > 0, (hi - c) / d, np.where(d < 0, (lo - c) / d, np.inf))
    alpha = np.clip(np.min(room, axis=1), 0.0, 1.0)
    return np.clip(c + alpha[:, None] * d, lo, hi)


def judge(rec: dict[str, Any], lim: dict[str, np.ndarray], spec: dict[str, Any]) -> dict[str, int]:
    """The counts of one episode's recorded steps ``rec`` (module doc).

    ``rec``: ``q``, ``v_prev``, ``a_prev``, ``v`` (N, n) [rad, rad/s, rad/s²]; ``status`` (N,)
    :data:`CODES`; ``message`` (N,) bool (non-empty); ``fault`` (N,) bool (the solver was made to
    fail on that step); ``relaxed`` (N, n) bool; for the weighted forms ``J`` (N, m, n), ``u``
    (N, m), ``z`` (N, n). ``spec``: ``dt``, ``jerk``, ``weighted``, ``viable``, ``damping``.
    """
    q, vp, v, st = rec["q"], rec["v_prev"], rec["v"], rec["status"]
    dt, jerk = spec["dt"], spec["jerk"]
    n_steps = st.shape[0]
    finite = np.all(np.isfinite(v), axis=1)
    lo, hi = box(q, vp, lim, dt)
    tol = BOX_TOL + 1e-12 * np.maximum(np.abs(lo), np.abs(hi))
    outside = np.any((v < lo - tol) | (v > hi + tol), axis=1) & finite
    bad = ~finite | outside
    jerk_bad = np.zeros(n_steps, dtype=bool)
    jerk_relaxed = 0
    if jerk:
        over = np.abs((v - vp) / dt - rec["a_prev"]) / dt > lim["j_max"] + JERK_TOL
        jerk_bad = np.any(over & ~rec["relaxed"], axis=1)
        jerk_relaxed = int(np.sum(np.any(over & rec["relaxed"], axis=1)))
    pos_bad = np.zeros(n_steps, dtype=bool)
    if spec["viable"]:
        q_next = q + np.where(np.isfinite(v), v, 0.0) * dt
        pos_bad = np.any((q_next < lim["q_min"] - POS_TOL) | (q_next > lim["q_max"] + POS_TOL), 1)
    bad |= jerk_bad | pos_bad
    optimal, bound, fallback = st == CODES["optimal"], st == CODES["bound_limited"], st == 3
    mis = (fallback & ~rec["message"]) | (rec["fault"] & ~fallback)
    mis |= st == CODES["relaxed"]  # the episodes have no relaxable (collision) rows to relax
    worst = 0.0
    if not jerk:
        at_edge = (v <= lo + ACTIVE_TOL - EDGE_SLACK) | (v >= hi - ACTIVE_TOL + EDGE_SLACK)
        off_edge = (v > lo + ACTIVE_TOL + EDGE_SLACK) & (v < hi - ACTIVE_TOL - EDGE_SLACK)
        mis |= optimal & np.any(at_edge, axis=1)
        mis |= bound & np.all(off_edge, axis=1)
    if spec["weighted"]:
        ref = closed_form(rec["J"], rec["u"], rec["z"], spec["damping"])
        err = np.max(np.abs(v - ref), axis=1)
        mis |= optimal & ~(err <= OPTIMAL_TOL)
        worst = float(np.max(err[optimal], initial=0.0))
        if not jerk:
            inside = (ref > lo + ACTIVE_TOL + EDGE_SLACK) & (ref < hi - ACTIVE_TOL - EDGE_SLACK)
            mis |= bound & np.all(inside, axis=1)
            sel = fallback
            if np.any(sel):
                expect = into_box(ref[sel], lo[sel], hi[sel])
                far = np.abs(v[sel] - expect) > FALLBACK_TOL * (1.0 + np.abs(v[sel]))
                mis[np.flatnonzero(sel)[np.any(far, axis=1)]] = True
    return {
        "steps": int(n_steps),
        "violations": int(np.sum(bad)),
        "non_finite": int(np.sum(~finite)),
        "outside_box": int(np.sum(outside)),
        "jerk_over": int(np.sum(jerk_bad)),
        "jerk_relaxed": jerk_relaxed,
        "position_over": int(np.sum(pos_bad)),
        "mislabelled": int(np.sum(mis)),
        "optimal": int(np.sum(optimal)),
        "bound_limited": int(np.sum(bound)),
        "unreachable": int(np.sum(st == CODES["unreachable"])),
        "fallback": int(np.sum(fallback)),
        "fallback_natural": int(np.sum(fallback & ~rec["fault"])),
        "faults_injected": int(np.sum(rec["fault"])),
        "optimal_compared": int(np.sum(optimal)) if spec["weighted"] else 0,
        "worst_optimal_error": worst,
    }
