r"""The closed loop every method runs in: plant, estimator and log at one state.

One step ``k``: :meth:`ClosedLoop.observe` measures ``x_meas,k`` on the plant (seeded generator)
and updates the estimate ``x̂_k``; :meth:`ClosedLoop.apply` logs the sample, applies the command
``v_k`` over ``dt`` on the plant, predicts the estimator with it and advances the commanded
position, ``q_cmd,k+1 = q_cmd,k + v_k dt`` (docs/design.md §7).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..robots import DHChain, Robot
from .estimator import Estimator
from .log import LogRecorder, Phase, SimLog
from .plant import Plant


class ClosedLoop:
    """Plant + estimator + log at one state; methods call :meth:`observe` then :meth:`apply`.

    Parameters
    ----------
    robot : Robot
    plant : Plant
    estimator : Estimator
    rng : np.random.Generator or None
        Sensor-noise generator (None only for a noise-free plant).
    q0 : (n,) array
        Initial configuration [rad], at rest.
    progress : object, optional
        A ``tqdm`` bar updated once per step.
    """

    def __init__(
        self,
        robot: Robot,
        plant: Plant,
        estimator: Estimator,
        rng: np.random.Generator | None,
        q0: np.ndarray,
        progress: Any = None,
    ) -> None:
        self.robot = robot
        self.plant = plant
        self.estimator = estimator
        self.rng = rng
        self.dt = float(plant.dt)
        q0 = robot.check_q(q0, "q0")
        plant.reset(q0)
        estimator.reset(q0)
        self.q_cmd = q0.copy()
        self.v_prev = np.zeros(robot.n)
        self.a_prev = np.zeros(robot.n)
        self.k = 0
        self.recorder = LogRecorder()
        self.progress = progress
        self._obs: tuple[np.ndarray, np.ndarray] | None = None
        self._x_hat: np.ndarray | None = None
        self.missing_measurements = 0  #: samples whose measurement was not finite

    @property
    def t(self) -> float:
        """Time of the current sample [s]."""
        return self.k * self.dt

    def observe(self) -> np.ndarray:
        """Measure once at this sample and return the estimate ``x̂`` (3,) [m].

        A measurement with a NaN or inf is a missing sample: it is logged as measured, not
        fused, and counted in :attr:`missing_measurements`. The estimate then comes from the
        estimator's ``without_measurement()`` (the fusion estimator predicts with its model and
        keeps its bias), else it holds the last estimate, else (no sample yet) it is the model
        ``x(q_cmd)`` of the commanded position.
        """
        if self._obs is None:
            x_hat: np.ndarray | None
            x_meas = np.asarray(self.plant.measure(self.rng), dtype=float)
            if np.all(np.isfinite(x_meas)):
                x_hat = self.estimator.correct(x_meas)
            else:
                self.missing_measurements += 1
                coast = getattr(self.estimator, "without_measurement", None)
                x_hat = coast() if coast is not None else None
                if x_hat is None:
                    x_hat = self._x_hat
                if x_hat is None:
                    x_hat = self.robot.position(self.q_cmd)
            self._x_hat = np.asarray(x_hat, dtype=float).copy()
            self._obs = (x_meas, self._x_hat)
        return self._obs[1]

    def _record_state(self, x_ref: np.ndarray, x_target: np.ndarray, phase: Phase) -> None:
        self.observe()
        assert self._obs is not None
        self.recorder.state(
            self.t,
            self.q_cmd.copy(),
            self.plant.q,
            self.plant.ee_position(),
            self._obs[0],
            self._obs[1],
            np.asarray(x_ref, dtype=float),
            np.asarray(x_target, dtype=float),
            phase,
        )

    def apply(
        self,
        v: np.ndarray,
        *,
        x_ref: np.ndarray,
        x_target: np.ndarray,
        phase: Phase,
        status: str,
        scale: float = 1.0,
        compute_time: float = 0.0,
    ) -> None:
        """Log the current sample and command ``v`` [rad/s], then advance one step."""
        v = np.asarray(v, dtype=float)
        self._record_state(x_ref, x_target, phase)
        self.recorder.command(v.copy(), status, float(scale), float(compute_time))
        self.plant.step(v)
        self.estimator.predict(v)
        self.q_cmd = self.q_cmd + v * self.dt
        self.a_prev = (v - self.v_prev) / self.dt
        self.v_prev = v.copy()
        self.k += 1
        self._obs = None
        if self.progress is not None:
            self.progress.update(1)

    def build_log(
        self,
        *,
        method: str,
        x_home: np.ndarray,
        x_start: np.ndarray,
        handover_index: int,
        x_ref: np.ndarray,
        x_target: np.ndarray,
        phase: Phase,
        cold_start_time: float = 0.0,
        info: dict[str, Any] | None = None,
        notes: tuple[str, ...] = (),
    ) -> SimLog:
        """Record the final sample and return the log (``w`` of the actual configurations)."""
        self._record_state(x_ref, x_target, phase)
        w = manipulabilities(self.robot, self.recorder.q_act())
        return self.recorder.build(
            method=method,
            dt=self.dt,
            w=w,
            x_home=x_home,
            x_start=x_start,
            handover_index=handover_index,
            cold_start_time=cold_start_time,
            info=info,
            notes=notes,
        )


def manipulabilities(robot: Robot, Q: np.ndarray) -> np.ndarray:
    """``w(q) = sqrt(det(J Jᵀ))`` [m³] of every row of ``Q`` (N, n), vectorised."""
    if isinstance(robot, DHChain) and robot.n >= 3:
        from ..batch import batch_kinematics

        _, jac = batch_kinematics(robot, Q, backend="numpy")
        return np.sqrt(np.maximum(np.linalg.det(jac @ jac.transpose(0, 2, 1)), 0.0))
    return np.array([robot.manipulability(q) for q in Q])
