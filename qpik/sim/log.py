"""The simulation log: one format for every method, everything the metrics need.

Indexing: ``N`` control steps. States are sampled at ``t_k = k dt``, ``k = 0..N`` (``N + 1``
rows); the command ``v_k`` is held over ``[t_k, t_{k+1})`` (``N`` rows). Before ``t_0`` the arm is
at rest (``v_{-1} = 0``), which the metrics use for the first acceleration and jerk.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np


class Phase(IntEnum):
    """What a sample belongs to."""

    COLD_START = 0  #: transition from ``q_home`` to the trajectory's start
    TRACKING = 1  #: trajectory tracking


@dataclass(frozen=True)
class SimLog:
    """A whole run of one method on one scenario (SI units).

    Attributes
    ----------
    method : str
        Name of the method that produced the log.
    dt : float
        Control period [s].
    t : (N+1,) array
        Sample times [s].
    q_cmd, q_act : (N+1, n) arrays
        Commanded and actual joint positions [rad].
    v_cmd : (N, n) array
        Commanded joint velocity over each step [rad/s].
    x_act : (N+1, 3) array
        True end-effector position [m].
    x_meas : (N+1, 3) array
        Measured end-effector position (with sensor noise) [m].
    x_est : (N+1, 3) array
        Estimate ``x̂`` used by the feedback [m].
    x_ref : (N+1, 3) array
        The controller's reference at each sample (a point of the transition segment during
        the cold start, of the time-warped trajectory during tracking) [m].
    x_target : (N+1, 3) array
        The trajectory point the method synchronises to: the trajectory's start while the
        trajectory clock has not started, the trajectory point after [m].
    w : (N+1,) array
        Manipulability of the actual configuration [m³].
    phase : (N+1,) int array
        :class:`Phase` of each sample (of the command issued at it).
    status : (N,) str array
        Per-step status (a :class:`~qpik.controller.StepStatus` value or a baseline's own).
    scale : (N,) array
        Task-scaling variable ``s`` of each step (1 when unused) [1].
    compute_time : (N,) array
        Wall time to compute each command [s].
    x_home, x_start : (3,) arrays
        Ends of the straight transition segment: ``x(q_home)`` and the trajectory start [m].
    handover_index : int
        First sample of the tracking phase (``0`` if there is no transition).
    cold_start_time : float
        Wall time of a one-off cold-start computation done before the run [s] (0 if none).
    info : dict
        Method-specific facts (cold-start status, iterations, chosen gains...).
    notes : tuple of str
        Honest remarks a reader must see (e.g. "teleports at t = 0").
    """

    method: str
    dt: float
    t: np.ndarray
    q_cmd: np.ndarray
    q_act: np.ndarray
    v_cmd: np.ndarray
    x_act: np.ndarray
    x_meas: np.ndarray
    x_est: np.ndarray
    x_ref: np.ndarray
    x_target: np.ndarray
    w: np.ndarray
    phase: np.ndarray
    status: np.ndarray
    scale: np.ndarray
    compute_time: np.ndarray
    x_home: np.ndarray
    x_start: np.ndarray
    handover_index: int
    cold_start_time: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def n_steps(self) -> int:
        """Number of control steps ``N``."""
        return int(self.v_cmd.shape[0])

    @property
    def handover_time(self) -> float:
        """Time of the first tracking sample [s]."""
        return float(self.t[self.handover_index])

    @property
    def error_true(self) -> np.ndarray:
        """``x_target − x_act`` (N+1, 3) [m]."""
        return self.x_target - self.x_act

    @property
    def error_measured(self) -> np.ndarray:
        """``x_target − x_meas`` (N+1, 3) [m]."""
        return self.x_target - self.x_meas

    def v_act(self) -> np.ndarray:
        """Actual joint velocity by forward differences ``(q_{k+1} − q_k)/dt`` (N, n) [rad/s]."""
        return np.diff(self.q_act, axis=0) / self.dt


class LogRecorder:
    """Collects one row per step and builds a :class:`SimLog`.

    Call :meth:`state` for every sample ``k = 0..N`` and :meth:`command` for every step
    ``k = 0..N-1`` (after the state of the same ``k``).
    """

    def __init__(self) -> None:
        self._s: dict[str, list[Any]] = {
            k: [] for k in ("t", "q_cmd", "q_act", "x_act", "x_meas", "x_est", "x_ref", "x_target")
        }
        self._s["phase"] = []
        self._c: dict[str, list[Any]] = {k: [] for k in ("v", "status", "scale", "compute_time")}

    def state(
        self,
        t: float,
        q_cmd: np.ndarray,
        q_act: np.ndarray,
        x_act: np.ndarray,
        x_meas: np.ndarray,
        x_est: np.ndarray,
        x_ref: np.ndarray,
        x_target: np.ndarray,
        phase: Phase,
    ) -> None:
        """Record sample ``k``."""
        s = self._s
        s["t"].append(t)
        s["q_cmd"].append(q_cmd)
        s["q_act"].append(q_act)
        s["x_act"].append(x_act)
        s["x_meas"].append(x_meas)
        s["x_est"].append(x_est)
        s["x_ref"].append(x_ref)
        s["x_target"].append(x_target)
        s["phase"].append(int(phase))

    def command(self, v: np.ndarray, status: str, scale: float, compute_time: float) -> None:
        """Record command ``k``."""
        c = self._c
        c["v"].append(v)
        c["status"].append(status)
        c["scale"].append(scale)
        c["compute_time"].append(compute_time)

    @property
    def n_states(self) -> int:
        """Samples recorded so far."""
        return len(self._s["t"])

    def q_act(self) -> np.ndarray:
        """The actual configurations recorded so far (samples, n) [rad]."""
        return np.asarray(self._s["q_act"])

    def build(
        self,
        *,
        method: str,
        dt: float,
        w: np.ndarray,
        x_home: np.ndarray,
        x_start: np.ndarray,
        handover_index: int,
        cold_start_time: float = 0.0,
        info: dict[str, Any] | None = None,
        notes: tuple[str, ...] = (),
    ) -> SimLog:
        """The finished log (``w`` computed by the caller from ``q_act``)."""
        s, c = self._s, self._c
        n_states, n_cmd = len(s["t"]), len(c["v"])
        if n_states != n_cmd + 1:
            raise RuntimeError(f"log has {n_states} samples for {n_cmd} commands (need N+1 and N)")
        return SimLog(
            method=method,
            dt=float(dt),
            t=np.asarray(s["t"], dtype=float),
            q_cmd=np.asarray(s["q_cmd"], dtype=float),
            q_act=np.asarray(s["q_act"], dtype=float),
            v_cmd=np.asarray(c["v"], dtype=float).reshape(n_cmd, -1),
            x_act=np.asarray(s["x_act"], dtype=float),
            x_meas=np.asarray(s["x_meas"], dtype=float),
            x_est=np.asarray(s["x_est"], dtype=float),
            x_ref=np.asarray(s["x_ref"], dtype=float),
            x_target=np.asarray(s["x_target"], dtype=float),
            w=np.asarray(w, dtype=float),
            phase=np.asarray(s["phase"], dtype=np.int8),
            status=np.asarray(c["status"], dtype=str),
            scale=np.asarray(c["scale"], dtype=float),
            compute_time=np.asarray(c["compute_time"], dtype=float),
            x_home=np.asarray(x_home, dtype=float),
            x_start=np.asarray(x_start, dtype=float),
            handover_index=int(handover_index),
            cold_start_time=float(cold_start_time),
            info=dict(info or {}),
            notes=tuple(notes),
        )
