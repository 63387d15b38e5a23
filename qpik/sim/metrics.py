r"""Metrics of docs/design.md §8 as functions of a :class:`~qpik.sim.log.SimLog`.

The same code serves every method. Definitions (``dt`` the control period, ``N`` steps):

* **Velocity** — commanded: the logged ``v_k``; actual: forward differences
  ``(q_{a,k+1} − q_{a,k})/dt``. Both are the average over step ``k``; for the commanded one that
  is exact (zero-order hold), and for the kinematic plant's lag the in-step actual velocity is
  monotone between samples (see :mod:`qpik.sim.plant`).
* **Acceleration, jerk** — backward differences of the velocity series at ``dt``, with the arm at
  rest before ``t = 0`` (``v_{-1} = 0``, ``a_{-1} = 0``): ``a_k = (v_k − v_{k−1})/dt``,
  ``j_k = (a_k − a_{k−1})/dt``. A first command ``v_0 ≠ 0`` therefore shows as an acceleration
  of ``v_0/dt``, which is what an arm at rest would have to do.
* **Over-limit samples** — a sample ``(k, joint)`` counts when it exceeds its limit by more than
  a fixed tolerance, ``tol = LIMIT_ATOL[quantity] + LIMIT_RTOL·|limit|``: ``1e-9`` rad,
  ``1e-9`` rad/s, ``1e-6`` rad/s², ``1e-3`` rad/s³ plus ``1e-9`` of the limit. It never depends
  on ``dt``, so a shorter control period cannot hide a violation. The rounding of the finite
  differences, ``8·ε·max(1, max|q|)·2^r / dt^r`` (``r`` = 0, 1, 2, 3 for position, velocity,
  acceleration, jerk; ``ε`` machine epsilon), is reported beside the counts
  (:attr:`LimitReport.resolution`): at ``dt <= 1e-4`` s it can exceed the jerk tolerance, and a
  reported jerk excess below it may be rounding rather than motion.
* **Path deviation** — distance of the actual end effector to the closed segment
  ``[x_home, x_start]`` over the transition: samples ``0..k`` with ``k`` the first sample at or
  after the handover where the true error is below ``sync_tolerance`` (the arm has *arrived*;
  this covers the lag after a teleport or a joint-space move, and methods without a transition
  phase), else the synchronisation sample, else the whole run.
* **Synchronisation time** — the first time after which the true error
  ``‖x_target − x_act‖`` stays below ``sync_tolerance`` (default 0.1 mm) to the end of the run;
  ``None`` if it does not.
* **Tracking error** — RMS and max of ``‖x_target − x_act‖`` (true) and ``‖x_target − x_meas‖``
  (measured) over the window ``[t_handover + window_skip, t_end]``.
* **Manipulability** — min and mean of ``w(q_act)`` over the cold-start and tracking samples.
* **Compute time** — median and 99th percentile of the per-step wall time; the cold start's
  total (its one-off computation plus the steps of the cold-start phase).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..trajectory import segment_distance
from .log import Phase, SimLog

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot

QUANTITIES = ("position", "velocity", "acceleration", "jerk")
SOURCES = ("commanded", "actual")
LIMIT_RTOL = 1e-9  # relative tolerance on a limit [1]
#: absolute tolerance of each quantity over its limit, in its SI unit
LIMIT_ATOL = {
    "position": 1e-9,  # [rad]
    "velocity": 1e-9,  # [rad/s]
    "acceleration": 1e-6,  # [rad/s²]
    "jerk": 1e-3,  # [rad/s³]
}
SYNC_TOLERANCE = 1e-4  # [m], the paper's ε = 0.1 mm


@dataclass(frozen=True)
class LimitViolation:
    """One sample of one joint over a limit.

    ``index`` is the row of the series (state sample for positions, step for the others),
    ``value`` the offending value and ``limit`` the bound it crossed (signed for positions:
    ``q_min`` or ``q_max``; the magnitude limit for the others), in SI units.
    """

    quantity: str
    source: str
    index: int
    t: float
    joint: int
    value: float
    limit: float


@dataclass(frozen=True)
class LimitReport:
    """Every sample over a position/velocity/acceleration/jerk limit, commanded and actual.

    Attributes
    ----------
    violations : tuple of LimitViolation
        All of them, ordered by quantity, source, index, joint.
    counts : dict
        ``"<quantity>_<source>" -> number of (sample, joint) pairs over the limit``. Jerk is
        absent when the robot has no jerk limit.
    peaks : dict
        ``"<quantity>_<source>" -> max |value|`` (position: max ``|q|``) in SI units.
    resolution : dict
        ``"<quantity>" -> 8 ε max(1, max|q|) 2^r / dt^r``: the rounding of the finite
        differences at the log's ``dt`` (information; the counts use the fixed
        :data:`LIMIT_ATOL`, :data:`LIMIT_RTOL`).
    """

    violations: tuple[LimitViolation, ...]
    counts: dict[str, int]
    peaks: dict[str, float]
    resolution: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True if no sample is over any limit."""
        return not self.violations

    @property
    def total(self) -> int:
        """Total number of violations."""
        return len(self.violations)


def differences(v: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(a, j)``: backward differences of velocities ``v`` (N, n) with rest before ``t = 0``."""
    v0 = np.vstack([np.zeros((1, v.shape[1])), v])
    a = np.diff(v0, axis=0) / dt
    a0 = np.vstack([np.zeros((1, v.shape[1])), a])
    return a, np.diff(a0, axis=0) / dt


def kinematic_series(log: SimLog) -> dict[str, dict[str, np.ndarray]]:
    """``{source: {quantity: array}}``: positions (N+1, n); velocity, acceleration, jerk (N, n)."""
    out = {}
    for source, q, v in (
        ("commanded", log.q_cmd, log.v_cmd),
        ("actual", log.q_act, log.v_act()),
    ):
        a, j = differences(v, log.dt)
        out[source] = {"position": q, "velocity": v, "acceleration": a, "jerk": j}
    return out


def limit_tolerance(quantity: str, limit: np.ndarray) -> np.ndarray:
    """How far a sample may exceed ``limit`` before it counts over it:
    ``LIMIT_ATOL[quantity] + LIMIT_RTOL |limit|`` (SI unit of ``quantity``, independent of
    ``dt``; infinite for an infinite limit, which nothing exceeds)."""
    return LIMIT_ATOL[quantity] + LIMIT_RTOL * np.abs(limit)


def _resolution(order: int, qscale: float, dt: float) -> float:
    """Rounding of an ``order``-th finite difference of positions of size ``qscale`` at ``dt``."""
    return float(8.0 * np.finfo(float).eps * qscale * (2.0**order) / dt**order)


def check_limits(log: SimLog, robot: Robot) -> LimitReport:
    """Report every sample of ``log`` over a joint limit of ``robot`` (commanded and actual).

    Parameters
    ----------
    log : SimLog
    robot : Robot
        Its ``limits`` (``q_min, q_max, v_max, a_max`` and optional ``j_max``) are checked.

    Returns
    -------
    LimitReport
    """
    lim = robot.limits
    series = kinematic_series(log)
    qscale = max(1.0, float(np.max(np.abs(log.q_cmd))), float(np.max(np.abs(log.q_act))))
    violations: list[LimitViolation] = []
    counts: dict[str, int] = {}
    peaks: dict[str, float] = {}
    bounds = {"velocity": lim.v_max, "acceleration": lim.a_max, "jerk": lim.j_max}
    resolution = {q: _resolution(r, qscale, log.dt) for r, q in enumerate(QUANTITIES)}
    for source in SOURCES:
        for quantity in QUANTITIES:
            x = series[source][quantity]
            key = f"{quantity}_{source}"
            peaks[key] = float(np.max(np.abs(x))) if x.size else 0.0
            if quantity == "position":
                tol_lo = limit_tolerance(quantity, lim.q_min)
                tol_hi = limit_tolerance(quantity, lim.q_max)
                over = (x < lim.q_min - tol_lo) | (x > lim.q_max + tol_hi)
                signed = np.where(x < lim.q_min, lim.q_min, lim.q_max)
            else:
                bound = bounds[quantity]
                if bound is None:
                    continue
                over = np.abs(x) > bound + limit_tolerance(quantity, bound)
                signed = np.broadcast_to(bound, x.shape)
            counts[key] = int(np.count_nonzero(over))
            times = log.t[: x.shape[0]]
            for k, i in zip(*np.nonzero(over), strict=True):
                violations.append(
                    LimitViolation(
                        quantity,
                        source,
                        int(k),
                        float(times[k]),
                        int(i),
                        float(x[k, i]),
                        float(signed[k, i]),
                    )
                )
    return LimitReport(tuple(violations), counts, peaks, resolution)


@dataclass(frozen=True)
class Metrics:
    """docs/design.md §8 metrics of one log (SI units: rad, rad/s, rad/s², rad/s³, m, m³, s)."""

    method: str
    peak_speed_cmd: float
    peak_speed_act: float
    peak_accel_cmd: float
    peak_accel_act: float
    peak_jerk_cmd: float
    peak_jerk_act: float
    over_limits: dict[str, int]
    handover_time: float
    handover_velocity_jump: float
    max_path_deviation: float
    sync_time: float | None
    tracking_window: tuple[float, float]
    tracking_rms_true: float
    tracking_max_true: float
    tracking_rms_meas: float
    tracking_max_meas: float
    w_min_cold_start: float
    w_mean_cold_start: float
    w_min_tracking: float
    w_mean_tracking: float
    step_time_median: float
    step_time_p99: float
    cold_start_compute_time: float
    info: dict[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def total_over_limits(self) -> int:
        """Sum of all over-limit counts."""
        return int(sum(self.over_limits.values()))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``None`` for undefined values)."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        d["tracking_window"] = list(self.tracking_window)
        d["notes"] = list(self.notes)
        d["info"] = _jsonable(self.info)
        return d


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def sync_index(log: SimLog, tolerance: float = SYNC_TOLERANCE) -> int | None:
    """First sample after which ``‖x_target − x_act‖ < tolerance`` holds to the end, or None."""
    err = np.linalg.norm(log.error_true, axis=1)
    bad = np.flatnonzero(err >= tolerance)
    if bad.size == 0:
        return 0
    k = int(bad[-1]) + 1
    return k if k < err.shape[0] else None


def transition_slice(log: SimLog, tolerance: float = SYNC_TOLERANCE) -> slice:
    """Samples of the transition (see module doc)."""
    h = log.handover_index
    err = np.linalg.norm(log.error_true[h:], axis=1)
    arrived = np.flatnonzero(err < tolerance)
    if arrived.size:
        return slice(0, h + int(arrived[0]) + 1)
    k = sync_index(log, tolerance)
    return slice(0, log.t.shape[0] if k is None else k + 1)


def path_deviation(log: SimLog, tolerance: float = SYNC_TOLERANCE) -> np.ndarray:
    """Distance [m] of the actual end effector to ``[x_home, x_start]`` over the transition."""
    sl = transition_slice(log, tolerance)
    return segment_distance(log.x_act[sl], log.x_home, log.x_start)


def tracking_window(log: SimLog, window_skip: float) -> np.ndarray:
    """Boolean mask of the samples in ``[t_handover + window_skip, t_end]``."""
    return log.t >= log.handover_time + window_skip - 1e-12


def _stats(x: np.ndarray) -> tuple[float, float]:
    if x.size == 0:
        return math.nan, math.nan
    return float(np.min(x)), float(np.mean(x))


def _rms_max(err: np.ndarray) -> tuple[float, float]:
    if err.shape[0] == 0:
        return math.nan, math.nan
    e = np.linalg.norm(err, axis=1)
    return float(np.sqrt(np.mean(e * e))), float(np.max(e))


def compute_metrics(
    log: SimLog,
    robot: Robot,
    *,
    sync_tolerance: float = SYNC_TOLERANCE,
    window_skip: float = 0.5,
) -> Metrics:
    """All §8 metrics of ``log`` against ``robot``'s limits (see the module doc).

    Parameters
    ----------
    log : SimLog
    robot : Robot
        Its joint limits define the over-limit counts.
    sync_tolerance : float
        Threshold of the synchronisation time [m].
    window_skip : float
        Start of the tracking window after the handover [s].
    """
    report = check_limits(log, robot)
    p = report.peaks
    h = log.handover_index
    v0 = np.vstack([np.zeros((1, log.v_cmd.shape[1])), log.v_cmd])
    jump = float(np.max(np.abs(v0[h + 1] - v0[h]))) if h < log.n_steps else math.nan
    dev = path_deviation(log, sync_tolerance)
    k_sync = sync_index(log, sync_tolerance)
    win = tracking_window(log, window_skip)
    rms_t, max_t = _rms_max(log.error_true[win])
    rms_m, max_m = _rms_max(log.error_measured[win])
    cold = log.phase == Phase.COLD_START
    track = log.phase == Phase.TRACKING
    ct = log.compute_time
    cold_cmd = cold[: log.n_steps]
    t_end = float(log.t[-1])
    return Metrics(
        method=log.method,
        peak_speed_cmd=p["velocity_commanded"],
        peak_speed_act=p["velocity_actual"],
        peak_accel_cmd=p["acceleration_commanded"],
        peak_accel_act=p["acceleration_actual"],
        peak_jerk_cmd=p["jerk_commanded"],
        peak_jerk_act=p["jerk_actual"],
        over_limits=report.counts,
        handover_time=log.handover_time,
        handover_velocity_jump=jump,
        max_path_deviation=float(np.max(dev)) if dev.size else math.nan,
        sync_time=None if k_sync is None else float(log.t[k_sync]),
        tracking_window=(min(log.handover_time + window_skip, t_end), t_end),
        tracking_rms_true=rms_t,
        tracking_max_true=max_t,
        tracking_rms_meas=rms_m,
        tracking_max_meas=max_m,
        w_min_cold_start=_stats(log.w[cold])[0],
        w_mean_cold_start=_stats(log.w[cold])[1],
        w_min_tracking=_stats(log.w[track])[0],
        w_mean_tracking=_stats(log.w[track])[1],
        step_time_median=float(np.median(ct)) if ct.size else math.nan,
        step_time_p99=float(np.percentile(ct, 99)) if ct.size else math.nan,
        cold_start_compute_time=log.cold_start_time + float(np.sum(ct[cold_cmd])),
        info=dict(log.info),
        notes=log.notes,
    )


def compute_time_stats(times: object) -> tuple[float, float]:
    """``(median, p99)`` [s] of wall times, e.g. of many cold starts."""
    arr = np.asarray(times, dtype=float)
    return float(np.median(arr)), float(np.percentile(arr, 99))


#: rows of the human-readable table: (label, attribute, scale, unit)
TABLE_ROWS = (
    ("peak |q̇| cmd", "peak_speed_cmd", 1.0, "rad/s"),
    ("peak |q̇| act", "peak_speed_act", 1.0, "rad/s"),
    ("peak |q̈| cmd", "peak_accel_cmd", 1.0, "rad/s²"),
    ("peak |q̈| act", "peak_accel_act", 1.0, "rad/s²"),
    ("peak |q⃛| cmd", "peak_jerk_cmd", 1.0, "rad/s³"),
    ("peak |q⃛| act", "peak_jerk_act", 1.0, "rad/s³"),
    ("samples over limits", "total_over_limits", 1.0, ""),
    ("handover time", "handover_time", 1.0, "s"),
    ("handover Δv", "handover_velocity_jump", 1.0, "rad/s"),
    ("max path deviation", "max_path_deviation", 1e3, "mm"),
    ("sync time", "sync_time", 1.0, "s"),
    ("tracking RMS true", "tracking_rms_true", 1e3, "mm"),
    ("tracking max true", "tracking_max_true", 1e3, "mm"),
    ("tracking RMS meas", "tracking_rms_meas", 1e3, "mm"),
    ("tracking max meas", "tracking_max_meas", 1e3, "mm"),
    ("w min cold start", "w_min_cold_start", 1e6, "cm³"),
    ("w mean cold start", "w_mean_cold_start", 1e6, "cm³"),
    ("w min tracking", "w_min_tracking", 1e6, "cm³"),
    ("w mean tracking", "w_mean_tracking", 1e6, "cm³"),
    ("step time median", "step_time_median", 1e6, "µs"),
    ("step time p99", "step_time_p99", 1e6, "µs"),
    ("cold start compute", "cold_start_compute_time", 1e3, "ms"),
)


def _fmt(value: float | None, scale: float) -> str:
    if value is None:
        return "never"
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    v = float(value) * scale
    if not math.isfinite(v):
        return "-"
    return f"{v:.4g}"


def format_table(metrics: list[Metrics]) -> str:
    """A plain-text table, one column per method (units in the row labels)."""
    head = ["metric"] + [m.method for m in metrics]
    rows = [head]
    for label, attr, scale, unit in TABLE_ROWS:
        name = f"{label} [{unit}]" if unit else label
        rows.append([name] + [_fmt(getattr(m, attr), scale) for m in metrics])
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = [
        "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in rows
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    if metrics:
        t0, t1 = metrics[0].tracking_window
        lines.append(
            f"tracking window: [t_handover + skip, t_end] (first method: {t0:.3f}–{t1:.3f} s)"
        )
    return "\n".join(lines)
