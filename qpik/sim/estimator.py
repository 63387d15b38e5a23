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
from typing import TYPE_CHECKING, Protocol

import numpy as np

from .._validation import check_scalar, check_vector
from ..errors import InvalidInputError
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
    """Model prediction + second-order filtered measurement bias (see module doc).

    Parameters
    ----------
    robot : Robot
        Needs ``n`` and ``position(q)``.
    dt : float
        Control period [s].
    lag : float
        Model actuator time constant ``T_d`` [s], ``>= 0``.
    time_constant : float
        Bias time constant ``τ_b`` [s], ``> 0``.
    """

    def __init__(self, robot: Robot, dt: float, lag: float, time_constant: float = 0.5):
        self.robot = robot
        self.n = int(robot.n)
        self.dt = check_scalar("dt", dt, low=0.0, low_open=True)
        self.lag = check_scalar("lag", lag, low=0.0)
        self.time_constant = check_scalar("time_constant", time_constant, low=0.0, low_open=True)
        self.gain = 1.0 - math.exp(-self.dt / self.time_constant)  # L [1]
        self.alpha, self.beta = lag_coefficients(self.dt, self.lag)
        self._q_cmd = np.zeros(self.n)
        self._q_act = np.zeros(self.n)
        self.bias = np.zeros(3)
        self._stage1 = np.zeros(3)

    def reset(self, q0: np.ndarray) -> None:
        q0 = check_vector("q0", q0, self.n)
        self._q_cmd = q0.copy()
        self._q_act = q0.copy()
        self.bias = np.zeros(3)
        self._stage1 = np.zeros(3)

    def predict(self, v: np.ndarray) -> None:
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


def make_estimator(
    kind: str, robot: Robot, dt: float, lag: float, time_constant: float = 0.5
) -> Estimator:
    """Build an estimator by name: ``"fusion"`` or ``"measurement"``."""
    if kind == "measurement":
        return MeasurementEstimator()
    if kind == "fusion":
        return FusionEstimator(robot, dt, lag, time_constant)
    raise InvalidInputError(f"estimator must be one of {ESTIMATORS}, got {kind!r}")
