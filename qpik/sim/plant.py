r"""Plants: what the controller's joint-velocity command acts on (docs/design.md §7).

A plant is anything that implements the small :class:`Plant` protocol: ``reset(q0)``,
``step(v)`` (apply the command ``v`` held over one period ``dt``), ``measure(rng)`` (the noisy
task-space feedback) plus the ground truth for the log (``q``, ``ee_position()``). The kinematic
plant below is the paper's §3.1; a MuJoCo plant implements the same protocol.

Kinematic plant
---------------
The controller commands ``v_k`` [rad/s] held over ``[t_k, t_k + dt)`` (zero-order hold of the
*velocity*), so the commanded position ramps linearly,
:math:`q_c(t_k + \tau) = q_{c,k} + v_k \tau`. The actuator is a first-order lag on position,
:math:`T_d \dot q_a + q_a = q_c`. Because the input is exactly a ramp over the step, the
discretisation below is exact (no approximation, no extra hold assumption):

.. math::

    q_a(t_k + \tau) = q_{c,k} + v_k(\tau - T_d) + (q_{a,k} - q_{c,k} + v_k T_d)\,e^{-\tau/T_d},

    q_{a,k+1} = \alpha\,q_{a,k} + (1-\alpha)\,q_{c,k} + \beta\,v_k, \qquad
    \alpha = e^{-dt/T_d}, \quad \beta = dt - T_d(1 - \alpha).

(If the commanded *position* were held instead, the exact update would be the classic ZOH one,
:math:`\beta = 0` with :math:`q_{c,k+1}` in place of :math:`q_{c,k}`; we integrate the velocity
because that is what the controller commands.) ``T_d = 0`` gives ``q_a = q_c``.

Written in the commanded positions, :math:`q_{a,k+1} = \alpha q_{a,k} + b_0 q_{c,k+1} +
b_1 q_{c,k}` with :math:`b_0 = \beta/dt`, :math:`b_1 = 1 - \alpha - b_0`. For ``0 < dt`` both
are ``>= 0`` and :math:`(b_0 + b_1)/(1-\alpha) = 1`: the lag is a *convex average* of past
commanded positions. Hence, from rest, every finite difference of the actual positions
(velocity, acceleration, jerk at ``dt``) is bounded by the largest one of the commanded
positions, and the actual position stays inside any interval the commanded one stays in.

Sensor: :math:`x_{meas} = x(q_a) + \mathcal N(0, \sigma^2 I_3)` from the caller's
``np.random.Generator``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from .._validation import check_scalar, check_vector
from ..errors import InvalidInputError

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.protocol import Robot


@runtime_checkable
class Plant(Protocol):
    """What a simulation needs from a plant (kinematic, MuJoCo, hardware shim)."""

    dt: float  # control period [s]

    def reset(self, q0: np.ndarray) -> None:
        """Put the arm at rest at ``q0`` (n,) [rad] (commanded = actual)."""
        ...

    def step(self, v: np.ndarray) -> np.ndarray:
        """Apply the joint-velocity command ``v`` (n,) [rad/s] over ``dt``; return actual ``q``."""
        ...

    def measure(self, rng: np.random.Generator | None) -> np.ndarray:
        """Task-space feedback ``x_meas`` (3,) [m] of the current actual state."""
        ...

    @property
    def q(self) -> np.ndarray:
        """Actual joint position (n,) [rad] (ground truth, for the log)."""
        ...

    def ee_position(self) -> np.ndarray:
        """Actual end-effector position (3,) [m] (ground truth, for the log)."""
        ...


def lag_coefficients(dt: float, lag: float) -> tuple[float, float]:
    """``(α, β)`` of the exact ramp-input update of the first-order lag (module doc)."""
    if lag == 0.0:
        return 0.0, dt
    alpha = math.exp(-dt / lag)
    return alpha, dt - lag * (1.0 - alpha)


class KinematicPlant:
    """Kinematic arm with a first-order position lag and Gaussian task-space noise.

    Parameters
    ----------
    robot : Robot
        Needs ``n`` and ``position(q)``.
    dt : float
        Control period [s], ``> 0``.
    lag : float
        Actuator time constant ``T_d`` [s], ``>= 0`` (paper: 5 ms).
    noise_std : float
        Sensor noise ``σ`` per axis [m], ``>= 0`` (paper: 0.5 mm).
    """

    def __init__(self, robot: Robot, dt: float = 1e-3, lag: float = 5e-3, noise_std: float = 5e-4):
        self.robot = robot
        self.n = int(robot.n)
        self.dt = check_scalar("dt", dt, low=0.0, low_open=True)
        self.lag = check_scalar("lag", lag, low=0.0)
        self.noise_std = check_scalar("noise_std", noise_std, low=0.0)
        self.alpha, self.beta = lag_coefficients(self.dt, self.lag)
        self._q_cmd = np.zeros(self.n)
        self._q_act = np.zeros(self.n)
        self._x_act: np.ndarray | None = None

    def reset(self, q0: np.ndarray) -> None:
        q0 = check_vector("q0", q0, self.n)
        self._q_cmd = q0.copy()
        self._q_act = q0.copy()
        self._x_act = None

    def step(self, v: np.ndarray) -> np.ndarray:
        v = check_vector("v", v, self.n)
        self._q_act = self.alpha * self._q_act + (1.0 - self.alpha) * self._q_cmd + self.beta * v
        self._q_cmd = self._q_cmd + v * self.dt
        self._x_act = None
        return self._q_act.copy()

    @property
    def q(self) -> np.ndarray:
        return self._q_act.copy()

    @property
    def q_cmd(self) -> np.ndarray:
        """Commanded joint position (n,) [rad], the integral of the commands."""
        return self._q_cmd.copy()

    @property
    def qd(self) -> np.ndarray:
        """Actual joint velocity at the sample, ``(q_c − q_a)/T_d`` (n,) [rad/s]."""
        if self.lag == 0.0:
            return np.full(self.n, np.nan)
        return (self._q_cmd - self._q_act) / self.lag

    def ee_position(self) -> np.ndarray:
        if self._x_act is None:
            self._x_act = self.robot.position(self._q_act)
        return self._x_act.copy()

    def measure(self, rng: np.random.Generator | None) -> np.ndarray:
        x = self.ee_position()
        if self.noise_std == 0.0:
            return x
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError(
                f"measure needs an np.random.Generator when noise_std={self.noise_std} > 0, "
                f"got {type(rng).__name__}"
            )
        return x + rng.normal(0.0, self.noise_std, 3)
