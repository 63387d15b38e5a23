r"""Time-optimal timing of a joint path under joint velocity, acceleration and jerk limits.

Given a joint path ``q(s)``, ``s ∈ [0, L]`` (``L`` the length of the Cartesian line [m], ``s``
its arc length), :func:`time_optimal` finds the fastest path motion ``s(t)`` whose joint motion

.. math::

    \dot q = q'(s)\,\dot s, \qquad \ddot q = q'(s)\,\ddot s + q''(s)\,\dot s^2, \qquad
    \dddot q = q'(s)\,\dddot s + 3\,q''(s)\,\dot s\,\ddot s + q'''(s)\,\dot s^3

stays within ``|q̇_j| ≤ v_j``, ``|q̈_j| ≤ a_j`` (and, best effort, ``|q⃛_j| ≤ j_j``), from
``ṡ(0) = sdot_start`` to rest at ``s = L`` (``docs/design.md`` §11).

Method: TOPP-RA (Pham & Pham 2018) solved exactly on a grid, :mod:`qpik.motion.phase_plane`.
It converges to the same duration as ``toppra`` (``tests/test_timing.py`` checks it on arm
paths and random ones).

Jerk (when ``j_max`` is given)
------------------------------
The bang-bang ``s̈`` jumps at the switching points. It is smoothed by a moving average of
width ``w`` [s] in time: ``s̃(t) = (1/w) ∫_{t−w}^{t} s(τ) dτ``, so ``s̃̈`` is continuous and
``s̃⃛(t) = (s̈(t) − s̈(t − w))/w``; each jump becomes a constant-jerk ramp of duration ``w``
(a few ``a_max/j_max``). Before ``t = 0`` the path is taken at constant speed ``sdot_start``
(zero ``s̈``), so the smoothed motion starts from ``(0, sdot_start, 0)``; with
``sdot_start > 0`` the bang-bang plan is solved on ``[δ, L]``, ``δ = sdot_start · w/2``, so that
the smoothed one still starts at ``s = 0`` and ends at rest at ``L``. The duration grows by
``w``. ``w`` starts at ``max |q_j'(s_i) Δs̈_i| / j_j`` over the jumps and grows (up to 4 times,
at most to a quarter of the duration) until the planned joint jerk is within 1 % of ``j_max``
at the check samples; the final time scaling takes the rest.

What is guaranteed
------------------
* ``s(0) = 0``, ``ṡ(0) = sdot_start`` (unless clamped), ``s(T) = L``, ``ṡ(T) = 0``; ``s`` is
  nondecreasing; with ``j_max`` also ``s̈(0) = s̈(T) = 0`` and ``s̈`` is continuous.
* From rest, a final uniform time scaling ``t → t·κ`` (``κ = max(1, ρ_v, √ρ_a, ∛ρ_j)``, ``ρ`` the
  peak ratio of the planned joint velocity, acceleration and jerk to the limits) makes the
  planned joint velocity, acceleration (and jerk, when ``j_max`` is set) within the limits at
  the check samples: the breakpoints of ``s̈`` and three equally spaced times between each two
  (with ``j_max``: the grid points and the grid points delayed by ``w``, and the midpoints).
  Between the samples the excess is of the order of the grid's discretisation error
  (``tests/test_timing.py`` states the tolerance it checks on dense samples).
* From a moving start (``sdot_start > 0``) the scaling would change the start speed, so it is
  not applied: the peak ratios are reported (:attr:`PathTiming.peak_ratios`), best effort.
* The jerk bound is best effort in general: the smoothing bounds the jerk of the switches, not
  the curvature terms ``3 q'' ṡ s̈ + q''' ṡ³``, which the time scaling covers at the samples.
  A controller's joint box enforces all bounds anyway; the plan only has to be close to them.

Interface for a controller (called at every replan)
---------------------------------------------------
* Needs the path as ``path(s, nu) -> (..., n)`` (the ``nu``-th derivative at ``s``, e.g. a
  :class:`scipy.interpolate.CubicSpline` through IK points along the line), or a tuple
  ``(q, dq, ddq[, dddq])`` of callables ``s -> (..., n)``; ``length`` ``L > 0`` [m] (a move of
  zero length needs no plan: :func:`time_optimal` rejects it); the joint limits
  ``v_max``, ``a_max``, optionally ``j_max``, each (n,); the current path speed ``sdot_start``
  [m/s] when replanning from a moving state.
* Returns :class:`PathTiming`: ``duration`` ``T`` [s], ``status``, and per cycle
  ``sample(t) -> (s, ṡ, s̈)`` [m, m/s, m/s²] and ``sdot(s)`` [m/s]; ``t`` is clipped to
  ``[0, T]``. Both evaluate precomputed arrays (a binary search and a few products); they
  accept scalars (returning floats) or arrays. The grid arrays ``s_grid``, ``sdot_grid``,
  ``sdot_limit`` and ``t_grid`` are there for plots.
* Cost per plan: the path derivatives at ``2 grid + 1`` points (and at ``4 grid`` points per
  jerk iteration, one or two) plus two compiled O(grid·(3n)²) passes. On the paper arm's default
  move (``grid = 1000``, numba) the smallest wall time is about 2 ms without and 3.5 ms with
  ``j_max`` (medians of 6 and 11 ms on a loaded machine; ``experiments/timing_vs_toppra.py``
  measures it; toppra takes ~55 ms on the same grid). Without numba the passes run as plain
  Python (the same source), ~0.4 s. The first call compiles them (cached on disk afterwards).
* Per cycle: :meth:`PathTiming.sample` at a float costs a few µs (a bisection and plain float
  arithmetic); :meth:`PathTiming.sdot` about ten.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_scalar, check_vector
from ..errors import InvalidInputError
from .acceleration_profile import AccelerationProfile, smoothed
from .phase_plane import TINY_SLOPE, PhasePlaneGrid, controllable, forward, phase_plane_grid
from .planning import BATCH, GRID_STAGE, PlanSteps, drain

#: at most this many widenings of the jerk smoothing
JERK_ITERATIONS = 4
#: the smoothing stops widening once the planned jerk is within this share over ``j_max`` (the
#: final time scaling takes the rest, ``∛1.01 − 1`` = 0.3 % of the duration at most) [1]
JERK_SLACK = 0.01
#: the smoothing width stays below this share of the bang-bang duration
MAX_SMOOTHING_SHARE = 0.25

PathDerivative = Callable[[np.ndarray, int], np.ndarray]


class TimingStatus(Enum):
    """How the plan relates to the requested start (none is an error)."""

    OK = "ok"  #: the plan starts at ``sdot_start``
    #: ``sdot_start`` exceeds the velocity limit at ``s = 0`` or the largest speed from which the
    #: path can still end at rest at ``L``: the plan starts from that largest speed instead
    START_CLAMPED = "start_clamped"


def _is_scalar(t: ArrayLike) -> bool:
    return isinstance(t, (int, float)) or np.ndim(t) == 0


@dataclass(frozen=True)
class PathTiming:
    """A time law ``s(t)`` along a joint path (:func:`time_optimal`).

    Attributes
    ----------
    duration : float
        ``T`` [s]: ``s(T) = L``, at rest.
    length : float
        ``L`` [m].
    status : TimingStatus
    sdot_start : float
        ``ṡ(0)`` of the plan [m/s] (the requested one unless clamped).
    smoothing : float
        Width ``w`` [s] of the jerk smoothing (0 without ``j_max``).
    time_scale : float
        ``κ ≥ 1``, the final uniform time scaling (module doc).
    peak_ratios : (3,) array
        Largest ``|q̇_j|/v_j``, ``|q̈_j|/a_j``, ``|q⃛_j|/j_j`` of the plan at the check samples
        (the limits times ``margin``; jerk ``nan`` without ``j_max``) [1].
    s_grid, sdot_grid, sdot_limit, t_grid : (N + 1,) arrays
        The grid [m], the bang-bang plan's ``ṡ`` on it [m/s] (before smoothing, after the time
        scaling), the velocity-limit curve ``√x_velocity`` [m/s], and the plan's time at each
        grid point [s] (before smoothing).
    """

    duration: float
    length: float
    status: TimingStatus
    sdot_start: float
    smoothing: float
    time_scale: float
    peak_ratios: np.ndarray
    s_grid: np.ndarray
    sdot_grid: np.ndarray
    sdot_limit: np.ndarray
    t_grid: np.ndarray
    _profile: AccelerationProfile = field(repr=False)
    _s_table: np.ndarray = field(repr=False)
    _v_table: np.ndarray = field(repr=False)

    def _raw(self, t: ArrayLike) -> tuple[Any, ...]:
        """``(s, ṡ, s̈, s⃛)`` at plan times ``t`` in the unscaled time of the profile."""
        if _is_scalar(t):
            tr = min(max(float(cast(float, t)), 0.0), self.duration) / self.time_scale
            return self._profile.smoothed_at(tr, self.smoothing)
        tr = np.clip(np.asarray(t, dtype=float), 0.0, self.duration) / self.time_scale
        return smoothed(self._profile, self.smoothing, tr)

    def _scaled(self, t: ArrayLike) -> tuple[np.ndarray, ...]:
        s, v, a, j = self._raw(t)
        k = self.time_scale
        return s, v / k, a / k**2, j / k**3

    def sample(self, t: ArrayLike) -> tuple[Any, Any, Any]:
        """``(s, ṡ, s̈)`` [m, m/s, m/s²] at time ``t`` [s], clipped to ``[0, T]``.

        ``t`` a float (floats returned) or an array (arrays of its shape).
        """
        s, v, a, _ = self._scaled(t)
        if _is_scalar(t):
            return float(s), float(v), float(a)
        return s, v, a

    def sdddot(self, t: ArrayLike) -> Any:
        """``s⃛`` [m/s³] at ``t`` [s] (0 without smoothing, where ``s̈`` is piecewise constant)."""
        j = self._scaled(t)[3]
        return float(j) if _is_scalar(t) else j

    def sdot(self, s: ArrayLike) -> Any:
        """``ṡ`` [m/s] when the plan passes ``s`` [m] (clipped to ``[0, L]``).

        Exact on the bang-bang plan (``ṡ² = ṡ_i² + 2 s̈_i (s − s_i)``); interpolated from
        ``4N + 1`` samples of the smoothed one, uniform in time.
        """
        sq = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        if self.smoothing == 0.0:
            prof = self._profile
            i = np.clip(np.searchsorted(prof.s, sq, side="right") - 1, 0, prof.u.shape[0] - 1)
            x = prof.v[i] ** 2 + 2.0 * prof.u[i] * (sq - prof.s[i])
            v = np.sqrt(np.maximum(x, 0.0)) / self.time_scale
        else:
            v = np.interp(sq, self._s_table, self._v_table)
        return float(v) if _is_scalar(s) else v


def _path_function(path: object, length: float) -> PathDerivative:
    """``path`` as ``f(s, nu) -> (len(s), n)`` for ``nu = 1, 2, 3`` (module doc)."""
    if isinstance(path, Sequence) and not isinstance(path, str):
        funcs = list(path)
        if not 3 <= len(funcs) <= 4 or not all(callable(f) for f in funcs):
            raise InvalidInputError(
                "path must be a callable path(s, nu) or a tuple (q, dq, ddq[, dddq]) of "
                f"callables, got a sequence of {len(funcs)} item(s)"
            )
        h = 1e-6 * length

        def tabled(s: np.ndarray, nu: int) -> np.ndarray:
            if nu < len(funcs):
                return np.asarray(funcs[nu](s), dtype=float)
            return (np.asarray(funcs[2](s + h)) - np.asarray(funcs[2](s - h))) / (2.0 * h)

        return tabled
    if not callable(path):
        raise InvalidInputError(
            f"path must be a callable path(s, nu) or a tuple of callables, got {type(path)!r}"
        )
    return lambda s, nu: np.asarray(path(s, nu), dtype=float)


def _derivatives(f: PathDerivative, s: np.ndarray, nu: int, n: int | None) -> np.ndarray:
    d = f(s, nu).reshape(s.shape[0], -1)
    if (n is not None and d.shape[1] != n) or not np.all(np.isfinite(d)):
        raise InvalidInputError(
            f"path(s, {nu}) must give finite values of shape ({s.shape[0]}, n) with n = {n} "
            f"joints, got shape {d.shape}"
        )
    return d


def _solve(
    f: PathDerivative, s0: float, length: float, grid: int, v: np.ndarray, a: np.ndarray, x0: float
) -> PlanSteps[tuple[AccelerationProfile, PhasePlaneGrid, bool]]:
    """The bang-bang plan on ``[s0, L]`` from ``ṡ² = x0``, in stages (:mod:`.planning`):
    ``(profile, grid, clamped)``."""
    s = np.linspace(s0, length, grid + 1)
    mid = 0.5 * (s[:-1] + s[1:])
    n = v.shape[0]
    yield GRID_STAGE
    d1, d2 = _derivatives(f, s, 1, n), _derivatives(f, s, 2, n)
    yield GRID_STAGE
    d1_mid, d2_mid = _derivatives(f, mid, 1, n), _derivatives(f, mid, 2, n)
    yield GRID_STAGE
    pg = phase_plane_grid(s, d1, d2, d1_mid, d2_mid, v, a)
    moving = np.abs(pg.a_coef) > TINY_SLOPE
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.where(moving, pg.bound / np.abs(pg.a_coef), np.inf)
        beta = np.where(moving, pg.b_coef / np.where(moving, pg.a_coef, 1.0), 0.0)
        still = np.where(moving, np.inf, pg.bound / np.abs(pg.b_coef))  # |B| x ≤ C alone
    x_cap = pg.x_velocity.copy()
    x_cap[:-1] = np.minimum(x_cap[:-1], np.min(still, axis=1))
    delta = np.diff(s)
    yield GRID_STAGE
    hi = controllable(alpha, beta, x_cap, delta)
    yield GRID_STAGE
    x, u = forward(alpha, beta, hi, delta, min(x0, hi[0]))
    return AccelerationProfile.from_grid(s, x, u), pg, x0 > hi[0] * (1.0 + 1e-12)


def _peaks(
    f: PathDerivative,
    prof: AccelerationProfile,
    width: float,
    t: np.ndarray,
    limits: list[np.ndarray],
) -> PlanSteps[np.ndarray]:
    """Largest ``|q̇|/v``, ``|q̈|/a``, ``|q⃛|/j`` over the joints and the profile times ``t``
    (chain rule) of ``prof`` smoothed by ``width`` [s], in batches of ``BATCH`` times."""
    out = np.array([0.0, 0.0, math.nan if len(limits) < 3 else 0.0])
    for start in range(0, t.shape[0], BATCH):
        yield GRID_STAGE
        s, v, a, j = smoothed(prof, width, t[start : start + BATCH])
        d1, d2 = _derivatives(f, s, 1, None), _derivatives(f, s, 2, None)
        out[0] = max(out[0], np.max(np.abs(d1 * v[:, None]) / limits[0]))
        acc = d1 * a[:, None] + d2 * (v**2)[:, None]
        out[1] = max(out[1], np.max(np.abs(acc) / limits[1]))
        if len(limits) == 3:
            d3 = _derivatives(f, s, 3, None)
            jerk = d1 * j[:, None] + 3.0 * d2 * (v * a)[:, None] + d3 * (v**3)[:, None]
            out[2] = max(out[2], np.max(np.abs(jerk) / limits[2]))
    return out


def _check_times(prof: AccelerationProfile, smoothing: float) -> np.ndarray:
    """Profile times at which the limits are checked (module doc): the breakpoints of ``s̈`` and
    three equally spaced times between each two (with smoothing: the midpoint)."""
    shares: tuple[float, ...]
    if smoothing == 0.0:
        b, shares = prof.t, (0.25, 0.5, 0.75)
    else:
        b, shares = np.union1d(prof.t, prof.t + smoothing), (0.5,)
    inner = [b[:-1] + f * (b[1:] - b[:-1]) for f in shares]
    return np.sort(np.concatenate([b, *inner]))


def _assemble(
    prof: AccelerationProfile,
    pg: PhasePlaneGrid,
    length: float,
    status: TimingStatus,
    smoothing: float,
    scale: float,
    peaks: np.ndarray,
) -> PathTiming:
    """A :class:`PathTiming` of ``prof`` smoothed by ``smoothing`` [s] and scaled by ``scale``."""
    return PathTiming(
        duration=scale * (prof.duration + smoothing),
        length=length,
        status=status,
        sdot_start=float(prof.v[0]) / scale,
        smoothing=smoothing,
        time_scale=scale,
        peak_ratios=peaks,
        s_grid=prof.s,
        sdot_grid=prof.v / scale,
        sdot_limit=np.sqrt(pg.x_velocity),
        t_grid=prof.t * scale,
        _profile=prof,
        _s_table=prof.s,
        _v_table=prof.v / scale,
    )


def _first_width(prof: AccelerationProfile, d1: np.ndarray, j_max: np.ndarray) -> float:
    """``max |q_j'(s_i) Δs̈_i| / j_j`` over the jumps of ``s̈`` at the knots (rest outside)."""
    jumps = np.diff(np.concatenate([[0.0], prof.u, [0.0]]))
    return float(np.max(np.abs(d1 * jumps[:, None]) / j_max))


def time_optimal(
    path: object, length: float, v_max: object, a_max: object, **kw: Any
) -> PathTiming:
    """The time-optimal time law along ``q(s)``, ``s ∈ [0, L]``, to rest at ``L`` (module doc).

    :func:`time_optimal_steps` run to its end in one call; the parameters are its.
    """
    return drain(time_optimal_steps(path, length, v_max, a_max, **kw))


def time_optimal_steps(
    path: object,
    length: float,
    v_max: object,
    a_max: object,
    *,
    j_max: object | None = None,
    grid: int = 1000,
    sdot_start: float = 0.0,
    margin: float = 1.0,
) -> PlanSteps[PathTiming]:
    """The time-optimal time law along ``q(s)``, ``s ∈ [0, L]``, to rest at ``L`` (module doc),
    in stages of bounded work (:mod:`qpik.motion.planning`; the checks of the arguments are the
    first stage).

    Parameters
    ----------
    path : callable or tuple of callables
        ``path(s, nu) -> (len(s), n)``, the ``nu``-th derivative ``d^nu q / ds^nu`` at the
        points ``s`` (``nu = 1, 2`` and, with ``j_max``, ``3``), e.g. a
        :class:`scipy.interpolate.CubicSpline`; or ``(q, dq, ddq[, dddq])``, callables
        ``s -> (len(s), n)`` (a missing ``dddq`` is a central difference of ``ddq``).
        Units rad, rad/m, rad/m², rad/m³.
    length : float
        ``L`` [m], > 0.
    v_max, a_max : (n,) arrays
        Joint limits [rad/s], [rad/s²], > 0.
    j_max : (n,) array, optional
        Joint jerk limit [rad/s³], > 0: smooth the switching points (module doc).
    grid : int
        Number of grid intervals ``N`` (>= 2).
    sdot_start : float
        ``ṡ(0)`` [m/s], >= 0 (replanning from a moving state).
    margin : float
        Share of the limits used, in ``(0, 1]``.
    """
    yield GRID_STAGE
    length = check_scalar("length", length, low=0.0, low_open=True)
    ds0 = check_scalar("sdot_start", sdot_start, low=0.0)
    eta = check_scalar("margin", margin, low=0.0, high=1.0, low_open=True)
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)) or grid < 2:
        raise InvalidInputError(f"grid must be an integer >= 2, got {grid!r}")
    f = _path_function(path, length)
    n = _derivatives(f, np.zeros(1), 1, None).shape[1]
    limits = [eta * _positive(name, x, n) for name, x in (("v_max", v_max), ("a_max", a_max))]
    if j_max is not None:
        limits.append(eta * _positive("j_max", j_max, n))
    grid = int(grid)
    yield GRID_STAGE
    prof, pg, clamped = yield from _solve(f, 0.0, length, grid, limits[0], limits[1], ds0**2)
    width = 0.0
    if j_max is None:
        peaks = yield from _peaks(f, prof, 0.0, _check_times(prof, 0.0), limits)
    else:
        prof, pg, width, peaks, again = yield from _smooth(f, prof, pg, length, grid, limits)
        clamped = clamped or again
    status = TimingStatus.START_CLAMPED if clamped else TimingStatus.OK
    scale = 1.0
    if prof.v[0] == 0.0:
        jerk_root = float(np.nan_to_num(peaks[2])) ** (1.0 / 3.0)
        scale = max(1.0, peaks[0], math.sqrt(peaks[1]), jerk_root)
    roots = np.array([scale, scale**2, scale**3])
    plan = _assemble(prof, pg, length, status, width, scale, peaks / roots)
    if width == 0.0:
        return plan
    t = np.linspace(0.0, prof.duration + width, 4 * grid + 1)
    s_parts, v_parts = [], []
    for start in range(0, t.shape[0], BATCH):
        yield GRID_STAGE
        s_b, v_b, _, _ = smoothed(prof, width, t[start : start + BATCH])
        s_parts.append(s_b)
        v_parts.append(v_b)
    s_table, v_table = np.concatenate(s_parts), np.concatenate(v_parts)
    return PathTiming(**{**plan.__dict__, "_s_table": s_table, "_v_table": v_table / scale})


def _smooth(
    f: PathDerivative,
    prof: AccelerationProfile,
    pg: PhasePlaneGrid,
    length: float,
    grid: int,
    limits: list[np.ndarray],
) -> PlanSteps[tuple[AccelerationProfile, PhasePlaneGrid, float, np.ndarray, bool]]:
    """The jerk smoothing (module doc), in stages: ``(profile, grid, w, peaks, clamped)``."""
    v0, bang_duration, clamped = float(prof.v[0]), prof.duration, False
    yield GRID_STAGE
    width = _first_width(prof, _derivatives(f, prof.s, 1, None), limits[2])
    for it in range(JERK_ITERATIONS + 1):
        cap = MAX_SMOOTHING_SHARE * bang_duration
        if v0 > 0.0:  # a moving start: solve on [δ, L], δ = ṡ0 w/2 ≤ L/2 (module doc)
            cap = min(cap, length / v0)
            width = min(width, cap)
            prof, pg, again = yield from _solve(
                f, v0 * width / 2, length, grid, limits[0], limits[1], v0**2
            )
            clamped = clamped or again
        width = min(width, cap)
        peaks = yield from _peaks(f, prof, width, _check_times(prof, width), limits)
        if peaks[2] <= 1.0 + JERK_SLACK or width >= cap or it == JERK_ITERATIONS:
            break
        width *= peaks[2]
    return prof, pg, width, peaks, clamped


def _positive(name: str, x: object, n: int) -> np.ndarray:
    arr = check_vector(name, x, n)
    if np.any(arr <= 0.0):
        raise InvalidInputError(f"{name} must be > 0 for every joint, got {arr!r}")
    return arr
