r"""The identification phase of the online cold start (``actuator_lag="identify"``).

The plan's margins need the lag ``T`` when the move is planned (:mod:`qpik.motion.actuator`), so
the lag is identified *before* the plan, from a short excitation at the home position: for
``IDENTIFY_CYCLES`` cycles (``N``, 0.12 s at 1 ms) every joint is commanded

.. math:: c_j(t) = A_j \sin(2\pi f t)\,\sin^2(\pi t / t_N), \qquad
          f = 3 / t_N, \quad A_j = \eta\, \min(v_{max,j}, a_{max,j} / (2\pi f)),

clipped into the box (``η`` = :data:`AMPLITUDE`): it starts and ends at rest with zero
acceleration, and its position returns to the home within the lag (the command's integral over
whole periods is 0). :class:`~qpik.motion.actuator.LagIdentifier` (``λ = 1``, a negligible
prior) regresses the measured joint positions ``q_measured`` on the commanded ones ``q`` every
cycle; after ``N`` cycles the estimate ``T̂_j ≥ 0`` is the model, the plan is made from rest
under its margins (over the following cycles, status ``PLANNING``) and the move runs as with a
given ``actuator_lag``. A coupled lag is identified by its diagonal (the per-joint regression).
The status reads :attr:`~qpik.motion.step.MotionStatus.IDENTIFYING` and the command kind
:attr:`~qpik.motion.step.CommandKind.IDENTIFY` meanwhile.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import check_scalar
from ..errors import InvalidInputError
from .actuator import MAX_TIME_CONSTANT, ActuatorLag, LagIdentifier, plan_controller
from .step import CommandKind, MotionStatus

if TYPE_CHECKING:  # pragma: no cover
    from ..controller import QPController
    from ..robots.limits import JointLimits
    from .step import MotionStep

#: cycles of the identification excitation
IDENTIFY_CYCLES = 120
#: ``η``: the excitation's share of the velocity and acceleration limits
AMPLITUDE = 0.1
#: periods of the excitation over the identification
PERIODS = 3
#: ``P_0`` of the regression [s²/rad²]: a prior of weight ``1/P_0`` on ``T = 0``, negligible
#: beside the excitation's ``Σ φ²`` (~1e-3 rad²/s² on the paper arm)
PRIOR_COVARIANCE = 1e12


class IdentifyPhase:
    """The identification cycles (module doc); the state lives on the ColdStart."""

    controller: QPController
    limits: JointLimits
    plan_limits: JointLimits
    actuator: ActuatorLag | None
    _plan_controller: QPController
    _identifier: LagIdentifier | None
    _reference_lag: float | None
    _status: MotionStatus
    _identify_cycles: int
    _n: int
    dt: float
    # a method of MovePhase (an annotation only: a stub here would shadow it in the MRO)
    _hold_command: Callable[..., np.ndarray]

    def _result(self, *args: Any, **kwargs: Any) -> MotionStep:
        raise NotImplementedError  # pragma: no cover

    def _setup_identify(
        self, controller: QPController, actuator_lag: object, reference_lag: float | None
    ) -> tuple[object, float | None]:
        """Set the identification up if ``actuator_lag`` is ``"identify"``; return the
        ``(actuator_lag, reference_lag)`` :func:`~qpik.motion.actuator.lag_model` builds now
        (None, None while the lag is identified)."""
        identify = isinstance(actuator_lag, str) and actuator_lag == "identify"
        self._identify_cycles = 0
        self._identifier = None
        if not identify:
            return actuator_lag, reference_lag
        self._reference_lag = (
            None
            if reference_lag is None
            else check_scalar("reference_lag", reference_lag, low=0.0, high=MAX_TIME_CONSTANT)
        )
        self._identifier = LagIdentifier(
            int(controller.robot.n), controller.config.dt, covariance=PRIOR_COVARIANCE
        )
        return None, None

    @property
    def identifying(self) -> bool:
        """Whether the next cycle identifies the lag (``actuator_lag="identify"``)."""
        return self._identifier is not None

    def _identify(
        self,
        q: np.ndarray,
        v_prev: np.ndarray,
        a_prev: np.ndarray | None,
        x_hat: np.ndarray,
        q_measured: np.ndarray | None,
    ) -> MotionStep:
        """One identification cycle: regress, then the excitation's command (module doc)."""
        ident = self._identifier
        assert ident is not None
        if q_measured is None:
            raise InvalidInputError(
                "q_measured: actuator_lag='identify' needs the measured joint positions [rad] "
                "every cycle while it identifies (step(..., q_measured=q_a))"
            )
        ident.update(q, q_measured)
        k = self._identify_cycles
        self._identify_cycles = k + 1
        if k >= IDENTIFY_CYCLES:
            self._identified(ident.time_constants)
            return self._result(
                self._hold_command(q, v_prev, a_prev), x_hat, x_hat, kind=CommandKind.HOLD
            )
        self._status = MotionStatus.IDENTIFYING
        t, span = (k + 1) * self.dt, IDENTIFY_CYCLES * self.dt
        f = PERIODS / span
        lim = self.limits
        amp = AMPLITUDE * np.minimum(lim.v_max, lim.a_max / (2.0 * math.pi * f))
        c = amp * (math.sin(2.0 * math.pi * f * t) * math.sin(math.pi * t / span) ** 2)
        v = self.controller.box(q, v_prev, a_prev).clip(c)
        return self._result(v, x_hat, x_hat, kind=CommandKind.IDENTIFY)

    def _identified(self, time_constants: np.ndarray) -> None:
        """The identified lag [s] (n,) becomes the model: its margins, the plan's QP."""
        self._identifier = None
        self.actuator = ActuatorLag(
            time_constants, self._n, self.dt, reference_lag=self._reference_lag
        )
        self.plan_limits = self.actuator.limits(self.limits)
        self._plan_controller = plan_controller(self.controller, self.plan_limits)
        self._status = MotionStatus.WORKING
