r"""End-effector estimators ``x̂`` for the feedback ``u = ẋ_d + K (x_d − x̂)`` (docs/design.md §7).

Two estimators share one small interface (``reset(q0)``, ``predict(v)``, ``correct(x_meas)``,
and ``without_measurement()`` for a sample whose measurement is missing, i.e. not finite):

* :class:`MeasurementEstimator` — ``x̂ = x_meas`` (the paper's raw feedback).
* :class:`FusionEstimator` — the model prediction fused with the measurement. The controller
  knows its own commands, so it runs the nominal plant model (the first-order lag of
  :mod:`qpik.sim.plant`, time constant ``T_d``) on them and predicts the actual joint position
  :math:`\hat q_a`, hence :math:`x_{pred} = x(\hat q_a)`. A slowly varying task-space bias
  :math:`b` absorbs what the model gets wrong (model error, a physics plant's gravity sag): it is
  the residual :math:`r_k = x_{meas,k} - x_{pred,k}` through a critically damped second-order
  low-pass filter, two first-order stages of time constant :math:`\tau_b`,

  .. math::

      c_k = c_{k-1} + L\,(r_k - c_{k-1}), \qquad b_k = b_{k-1} + L\,(c_k - b_{k-1}), \qquad
      \hat x_k = x_{pred,k} + b_k, \qquad L = 1 - e^{-dt/\tau_b}.

  A constant model error is removed (unit DC gain, settling in a few :math:`\tau_b`). Why two
  stages: the noise reaches the command through ``K b``; with one stage each step's noise
  moves ``b`` by ``L σ`` directly, and the second difference of that white sequence (the
  command's jerk, ``/dt²``) is ~``K L σ |J⁺| / dt²`` ≈ 10³ rad/s³ on the paper arm; the second
  stage makes the increments of ``b`` smooth and the jerk ~``L`` times smaller. The estimate's
  noise is below the one-stage value :math:`\sigma\sqrt{L/(2-L)}` per axis (0.016 mm for
  σ = 0.5 mm, ``dt = 1 ms``, ``τ_b = 0.5 s``). When the model is exact (the kinematic plant)
  the bias stays at zero mean.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .._validation import check_scalar, check_vector
from ..errors import InvalidInputError
from ..motion.actuator import check_time_constants, discrete_lag
from .plant import lag_coefficients

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot


class Estimator(Protocol):
    """Turns commands and measurements into the feedback estimate ``x̂`` (3,) [m]."""

    def reset(self, q0: np.ndarray) -> None:
        """Start at rest at ``q0`` [rad]."""
        ...

    def predict(self, v: np.ndarray) -> None:
        """Account for the command ``v`` [rad/s] applied over the last period."""
        ...

    def correct(self, x_meas: np.ndarray) -> np.ndarray:
        """Fuse a measurement [m]; return ``x̂`` [m]."""
        ...


class MeasurementEstimator:
    """``x̂ = x_meas``: feedback straight from the sensor; a missing sample holds the last one."""

    def __init__(self) -> None:
        self._last: np.ndarray | None = None

    def reset(self, q0: np.ndarray) -> None:
        self._last = None

    def predict(self, v: np.ndarray) -> None:
        return None

    def correct(self, x_meas: np.ndarray) -> np.ndarray:
        self._last = np.asarray(x_meas, dtype=float).copy()
        return self._last.copy()

    def without_measurement(self) -> np.ndarray | None:
        """The last good measurement [m] (None before the first one)."""
        return None if self._last is None else self._last.copy()


class FusionEstimator:
    r"""Model prediction + second-order filtered measurement bias (see module doc).

    Parameters
    ----------
    robot : Robot
        Needs ``n`` and ``position(q)``.
    dt : float
        Control period [s].
    lag : float, (n,) or (n, n) array, or callable
        Model actuator time constant ``T_d`` [s], ``>= 0``; per joint; a configuration's
        ``lag(q̂_a)`` (e.g. :meth:`MujocoPlant.lag_matrix
        <qpik.sim.plants.MujocoPlant.lag_matrix>`), re-evaluated every :data:`LAG_REFRESH`
        seconds of commands; or a coupled lag
        :math:`\mathcal T \dot q_a + q_a = q_c` (:mod:`qpik.motion.actuator`), whose exact
        ramp update is :math:`e_{k+1} = A e_k + (I - A)\mathcal T v_k` on
        :math:`e = q_c - q_a`, :math:`A = e^{-dt\,\mathcal T^{-1}}` (the scalar one's
        :math:`\alpha, \beta` on every joint).
    time_constant : float
        Bias time constant ``τ_b`` [s], ``> 0``.
    """

    def __init__(self, robot: Robot, dt: float, lag: Any, time_constant: float = 0.5):
        self.robot = robot
        self.n = int(robot.n)
        self.dt = check_scalar("dt", dt, low=0.0, low_open=True)
        self._coupled: tuple[np.ndarray, np.ndarray] | None = None  # (A, (I − A) T)
        self._lag_of: Callable[[np.ndarray], np.ndarray] | None = None
        self._refresh = max(1, round(LAG_REFRESH / self.dt))
        self._steps = 0
        if callable(lag):
            self._lag_of = lag
            lag = np.asarray(lag(np.zeros(self.n)), dtype=float)
        if np.ndim(lag) == 0:
            self.lag = check_scalar("lag", lag, low=0.0)
        else:
            self.lag = self._set_lag(lag)
        self.time_constant = check_scalar("time_constant", time_constant, low=0.0, low_open=True)
        self.gain = 1.0 - math.exp(-self.dt / self.time_constant)  # L [1]
        self.alpha, self.beta = lag_coefficients(self.dt, self.lag)
        self._q_cmd = np.zeros(self.n)
        self._q_act = np.zeros(self.n)
        self.bias = np.zeros(3)
        self._stage1 = np.zeros(3)

    def _set_lag(self, lag: object) -> float:
        """The coupled model of ``lag`` (n,) or (n, n) [s]; returns its largest ``T_jj``."""
        T = check_time_constants("lag", lag, self.n)
        A, _ = discrete_lag(T, self.dt)
        T_m = np.diag(T) if T.ndim == 1 else T
        self._coupled = (A, (np.eye(self.n) - A) @ T_m)
        return float(np.max(np.diag(T_m)))

    def reset(self, q0: np.ndarray) -> None:
        q0 = check_vector("q0", q0, self.n)
        self._steps = 0
        self._q_cmd = q0.copy()
        self._q_act = q0.copy()
        self.bias = np.zeros(3)
        self._stage1 = np.zeros(3)

    def predict(self, v: np.ndarray) -> None:
        if self._lag_of is not None and self._steps % self._refresh == 0:
            self._set_lag(self._lag_of(self._q_act))
        self._steps += 1
        if self._coupled is not None:
            A, B = self._coupled
            e = A @ (self._q_cmd - self._q_act) + B @ v
            self._q_cmd = self._q_cmd + v * self.dt
            self._q_act = self._q_cmd - e
            return
        self._q_act = self.alpha * self._q_act + (1.0 - self.alpha) * self._q_cmd + self.beta * v
        self._q_cmd = self._q_cmd + v * self.dt

    def prediction(self) -> np.ndarray:
        """``x_pred = x(q̂_a)`` (3,) [m]."""
        return self.robot.position(self._q_act)

    def without_measurement(self) -> np.ndarray:
        """``x̂ = x_pred + b`` with the bias kept: the model predicts through a missing sample."""
        return self.prediction() + self.bias

    def correct(self, x_meas: np.ndarray) -> np.ndarray:
        x_pred = self.prediction()
        r = np.asarray(x_meas, dtype=float) - x_pred
        self._stage1 = self._stage1 + self.gain * (r - self._stage1)
        self.bias = self.bias + self.gain * (self._stage1 - self.bias)
        return x_pred + self.bias


ESTIMATORS = ("fusion", "measurement")
#: period [s] of re-evaluating a configuration-dependent model lag ``lag(q̂_a)``
LAG_REFRESH = 0.01


def make_estimator(
    kind: str, robot: Robot, dt: float, lag: Any, time_constant: float = 0.5
) -> Estimator:
    """Build an estimator by name: ``"fusion"`` or ``"measurement"``."""
    if kind == "measurement":
        return MeasurementEstimator()
    if kind == "fusion":
        return FusionEstimator(robot, dt, lag, time_constant)
    raise InvalidInputError(f"estimator must be one of {ESTIMATORS}, got {kind!r}")
