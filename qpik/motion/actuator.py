r"""The actuator model of the cold start: a first-order lag per joint (docs/design.md §6a).

Model
-----
Joint ``j`` follows its velocity command ``c_j`` (zero-order hold over each period ``dt``)
through a first-order lag, :math:`T_j \dot w_j + w_j = c_j` (``w`` the actual velocity),
i.e. :math:`T_j \dot q_a + q_a = q_c` on positions: the paper's kinematic plant
(:mod:`qpik.sim.plant`) and, on its diagonal, a velocity servo (:mod:`qpik.sim.plants.servo`).
At the samples it is exact:

.. math:: w_{k+1} = \alpha_j w_k + (1 - \alpha_j) c_k, \qquad \alpha_j = e^{-dt/T_j}.

Compensation
------------
:class:`ActuatorLag` makes every joint follow the plan's velocity ``v`` (the QP's output)
through one common lag ``T_r`` (``reference_lag``): the model's reference velocity
:math:`w^r_{k+1} = \alpha_r w^r_k + (1 - \alpha_r) v_k` is what each joint should reach at the
next sample, and the exact discrete inverse of joint ``j``'s lag gives the command

.. math:: c_{j,k} = \frac{w^r_{j,k+1} - \alpha_j \hat w_{j,k}}{1 - \alpha_j}, \qquad
          \hat w_{k+1} = \alpha_j \hat w_k + (1 - \alpha_j) c_k,

``ŵ`` the model's actual velocity, updated with the command actually sent (so a command the box
clipped is made up in the next cycles). ``T_r = 0`` is the full compensation, to first order
:math:`c = v + T_j \dot v`; ``T_r = \max_j T_j`` (the default) only equalises the joints: every
joint then lags like the slowest, the end effector stays on the line (a convex average of points
of one straight segment, below), and a joint whose ``T_j = T_r`` is not compensated at all.

Margins
-------
On a ramp ``v_k = v_0 + a k dt`` the inverse settles at :math:`c - v = (D_j - D_r)\,a` with the
discrete lags :math:`D = dt/(1 - \alpha)` (≈ ``T + dt/2``; ``D = dt`` for ``T = 0``). With
:math:`\Delta_j = |D_j - D_r|` the plan and the plan's QP use the reduced limits

.. math:: j'_j = j_{max}\,\frac{dt}{dt + 2\Delta_j}, \quad a'_j = a_{max} - \Delta_j j'_j,
          \quad v'_j = v_{max} - \Delta_j a'_j,

so that :math:`|v| + \Delta_j |a| \le v_{max}` and :math:`|a| + \Delta_j |j| \le a_{max}`:
the command, velocity and acceleration of the compensated motion fit the box, and its jerk
:math:`j + \Delta_j (j_k - j_{k-1})/dt \le j'(1 + 2\Delta_j/dt) = j_{max}`. The box stays the
hard constraint (the command is clipped into it). ``Δ = 0`` (every ``T_j = T_r``) leaves the
limits unchanged: the lag of a command inside the box is a convex average of commanded
positions (:mod:`qpik.sim.plant`), so the actual motion is inside the limits too.

The feedback compares the measured position with the same lag of the reference,
:math:`x^r_{k+1} = \alpha_r x^r_k + (1 - \alpha_r) x_{d,k} + \beta_r (x_{d,k+1} - x_{d,k})/dt`,
:math:`\beta_r = dt - T_r (1 - \alpha_r)` (the plant's exact ramp update): on a straight line a
convex average of points of the segment, so ``x^r`` never leaves it.

Identification
--------------
:class:`LagIdentifier` estimates ``T_j`` online from the measured joint positions ``q_a`` and
the commanded ones ``q_c`` (the integral of the commands): the model
:math:`q_c - q_a = T \dot q_a` is linear in ``T``; with the regressor
:math:`\varphi_k = (q_{a,k+1} - q_{a,k-1}) / (2 dt)` and :math:`r_k = q_{c,k} - q_{a,k}`,
recursive least squares with forgetting factor ``λ`` per joint,

.. math:: g = \frac{P\varphi}{\lambda + \varphi^2 P}, \quad \hat T \leftarrow \hat T
          + g\,(r - \varphi \hat T), \quad P \leftarrow (P - g \varphi P)/\lambda,

which for ``λ = 1`` is the least-squares :math:`\hat T = \sum \varphi r / \sum \varphi^2`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .._validation import check_scalar
from ..controller import ACTIVE_TOL, StepResult, StepStatus
from ..errors import InvalidInputError

if TYPE_CHECKING:  # pragma: no cover
    from ..bounds import JointBox
    from ..controller import QPController
    from ..robots.limits import JointLimits

__all__ = ["ActuatorLag", "LagIdentifier", "check_time_constants", "command_step", "lag_model"]

#: the largest time constant accepted [s]
MAX_TIME_CONSTANT = 10.0


def check_time_constants(name: str, value: object, n: int) -> np.ndarray:
    """``T`` [s] from a scalar, a per-joint (n,) sequence or a coupled (n, n) matrix: finite,
    entries of a vector in ``[0, 10]`` s, a matrix's eigenvalues with real parts in
    ``(0, 10]`` s.

    Raises
    ------
    InvalidInputError
        Naming ``name``, the value and what is valid.
    """
    valid = f"a number, {n} numbers or an ({n}, {n}) matrix [s]"
    if isinstance(value, bool):
        raise InvalidInputError(f"{name} must be {valid}, not a bool, got {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be {valid}, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape not in ((n,), (n, n)):
        raise InvalidInputError(
            f"{name} must be {valid} (one per joint), got shape {arr.shape}: {value!r}"
        )
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite, got {value!r}")
    if arr.ndim == 1:
        bad = np.flatnonzero((arr < 0.0) | (arr > MAX_TIME_CONSTANT))
        if bad.size:
            i = int(bad[0])
            raise InvalidInputError(
                f"{name}[{i}]={float(arr[i])!r} s is not a time constant in [0, "
                f"{MAX_TIME_CONSTANT}] s"
            )
        return arr
    eig = np.linalg.eigvals(arr).real
    if np.any(eig <= 0.0) or np.any(eig > MAX_TIME_CONSTANT):
        raise InvalidInputError(
            f"{name}: a lag matrix needs eigenvalues with real parts in (0, "
            f"{MAX_TIME_CONSTANT}] s, got {np.sort(eig).tolist()}"
        )
    return arr


def discrete_lag(time_constants: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, D)`` (n, n) of the lag ``T`` [s] ((n,) or (n, n)) at ``dt`` [s]:
    ``A = exp(−dt T⁻¹)`` (``α = exp(−dt/T)`` on the diagonal of a vector, 0 for ``T = 0``) and
    the discrete lag ``D = dt (I − A)⁻¹`` [s] (module doc)."""
    T = np.asarray(time_constants, dtype=float)
    if T.ndim == 1:
        with np.errstate(divide="ignore"):
            alpha = np.where(T > 0.0, np.exp(-dt / np.where(T > 0.0, T, 1.0)), 0.0)
        return np.diag(alpha), np.diag(dt / (1.0 - alpha))
    lam, V = np.linalg.eig(T)  # real for K⁻¹M (similar to a symmetric matrix); else expm
    if np.all(np.abs(lam.imag) <= 1e-12 * np.abs(lam.real)) and np.linalg.cond(V) < 1e8:
        lam, V = lam.real, V.real
        A = (V * np.exp(-dt / lam)) @ np.linalg.inv(V)
    else:
        from scipy.linalg import expm

        A = expm(-dt * np.linalg.inv(T))
    return A, dt * np.linalg.inv(np.eye(T.shape[0]) - A)


class ActuatorLag:
    r"""A first-order lag of the joints and its compensation (module doc).

    Parameters
    ----------
    time_constants : float, (n,) or (n, n) array
        ``T`` [s]: one per joint (a scalar: every joint), in ``[0, 10]``, or a coupled lag
        :math:`\mathcal T \dot w + w = c` (e.g. :meth:`MujocoPlant.lag_matrix
        <qpik.sim.plants.MujocoPlant.lag_matrix>`).
    n : int
        Number of joints.
    dt : float
        Control period [s], ``> 0``.
    reference_lag : float, optional
        ``T_r`` [s], in ``[0, 10]``: the lag every joint keeps behind the plan (default the
        largest diagonal ``T_jj``; 0: full compensation).

    Raises
    ------
    InvalidInputError
        A negative, NaN or infinite time constant, or the wrong number of them, before any
        state is set.
    """

    def __init__(
        self, time_constants: object, n: int, dt: float, *, reference_lag: float | None = None
    ) -> None:
        T = check_time_constants("actuator_lag", time_constants, n)
        dt = check_scalar("dt", dt, low=0.0, low_open=True)
        diagonal = T if T.ndim == 1 else np.diag(T)
        T_r = (
            float(np.max(diagonal))
            if reference_lag is None
            else check_scalar("reference_lag", reference_lag, low=0.0, high=MAX_TIME_CONSTANT)
        )
        self.time_constants = T
        self.reference_lag = T_r
        self.dt = dt
        self.A, D = discrete_lag(T, dt)
        #: ``(I − A)⁻¹`` (n, n): the lag's exact discrete inverse
        self.inverse = np.linalg.inv(np.eye(n) - self.A)
        # a per-joint lag: the diagonals, for elementwise products in the cycle
        self._diagonal = (
            (np.diag(self.A).copy(), np.diag(self.inverse).copy()) if T.ndim == 1 else None
        )
        alpha_r, D_r = discrete_lag(np.array([T_r]), dt)
        self.alpha_r = float(alpha_r[0, 0])
        self.beta_r = dt - T_r * (1.0 - self.alpha_r)
        #: ``Δ_j = Σ_l |D − D_r I|_jl`` [s], the compensation's share of the limits (module doc)
        self.margin = np.sum(np.abs(D - float(D_r[0, 0]) * np.eye(n)), axis=1)
        self.reset()

    def reset(self) -> None:
        """At rest: the model's actual and reference velocities zero, no task reference."""
        n = self.A.shape[0]
        self._w = np.zeros(n)  # ŵ, the model's actual velocity [rad/s]
        self._w_ref = np.zeros(n)  # w^r, the reference velocity [rad/s]
        self._x_ref: np.ndarray | None = None  # x^r [m]

    def limits(self, limits: JointLimits) -> JointLimits:
        """The reduced limits ``v', a', j'`` the plan and its QP use (module doc; without a
        jerk limit the acceleration takes the jerk's rule, ``a' = a_max dt/(dt + 2Δ)``)."""
        m, dt = self.margin, self.dt
        if not np.any(m > 1e-12 * dt):
            return limits
        share = dt / (dt + 2.0 * m)  # a step of the highest derivative bounded, over one period
        if limits.j_max is None:
            j, a = None, limits.a_max * share
        else:
            j = limits.j_max * share
            a = limits.a_max - m * j
        v = limits.v_max - m * a
        if np.any(a <= 0.0) or np.any(v <= 0.0):
            raise InvalidInputError(
                f"actuator_lag: the lag margins {m.tolist()} s leave no velocity or "
                f"acceleration within the limits (v' = {v.tolist()}, a' = {a.tolist()})"
            )
        return limits.with_overrides(v_max=v, a_max=a, j_max=j)

    def observe(self, v_prev: np.ndarray) -> None:
        """The command ``v_prev`` (n,) [rad/s] sent last cycle: ``ŵ ← A ŵ + (I − A) c``."""
        if self._diagonal is not None:
            alpha = self._diagonal[0]
            self._w = alpha * (self._w - v_prev) + v_prev
        else:
            self._w = self.A @ (self._w - v_prev) + v_prev

    def command(self, v: np.ndarray) -> np.ndarray:
        """The command ``c = (I − A)⁻¹ (w^r_{k+1} − A ŵ)`` (n,) [rad/s] that brings the joints
        to ``w^r_{k+1}`` given the plan's velocity ``v`` (n,) [rad/s]; advances ``w^r``."""
        self._w_ref = self.alpha_r * self._w_ref + (1.0 - self.alpha_r) * v
        if self._diagonal is not None:
            alpha, inverse = self._diagonal
            return inverse * (self._w_ref - alpha * self._w)
        return self.inverse @ (self._w_ref - self.A @ self._w)

    def reference(self, x_d: np.ndarray) -> np.ndarray:
        """``x^r`` [m] of this cycle (``x_d`` (m,) the plan's reference, the first one)."""
        if self._x_ref is None:
            self._x_ref = np.array(x_d, dtype=float)
        return self._x_ref

    def advance_reference(self, x_d: np.ndarray, x_next: np.ndarray) -> None:
        """``x^r ← α_r x^r + (1 − α_r) x_d + β_r (x_next − x_d)/dt`` (the ramp ``x_d → x_next``
        over this period)."""
        x_r = self.reference(x_d)
        a, b = self.alpha_r, self.beta_r / self.dt
        self._x_ref = a * x_r + (1.0 - a) * x_d + b * (x_next - x_d)


def command_step(plan: StepResult, command: np.ndarray, box: JointBox) -> StepResult:
    """The step of the command sent: the plan QP's result ``plan`` with ``v`` the compensated
    ``command`` (n,) [rad/s] clipped into ``box`` (the command's own box, the real limits),
    ``box`` and ``active`` that box's; ``status`` ``BOUND_LIMITED`` where the plan's was
    ``OPTIMAL`` but the command sits at an edge of the box (clipped or not), the plan's
    otherwise (``FALLBACK``, ``UNREACHABLE``, ``RELAXED``, ``BOUND_LIMITED`` kept)."""
    v = np.minimum(np.maximum(command, box.lo), box.hi)
    active = (v <= box.lo + ACTIVE_TOL) | (v >= box.hi - ACTIVE_TOL)
    status = plan.status
    if status is StepStatus.OPTIMAL and active.any():
        status = StepStatus.BOUND_LIMITED
    return StepResult(
        v=v, status=status, box=box, active=active, scale=plan.scale, x=plan.x, w=plan.w,
        solve_time=plan.solve_time, message=plan.message, unreachable=plan.unreachable,
        levels=plan.levels, levels_solved=plan.levels_solved, relaxation=plan.relaxation,
    )  # fmt: skip


def lag_model(
    controller: QPController, actuator_lag: object | None, reference_lag: float | None
) -> ActuatorLag | None:
    """The :class:`~qpik.motion.actuator.ActuatorLag` of ``actuator_lag`` (None: none)."""
    if actuator_lag is None:
        if reference_lag is not None:
            raise InvalidInputError(
                f"reference_lag={reference_lag!r} s needs an actuator_lag (the joints' lags)"
            )
        return None
    return ActuatorLag(
        actuator_lag, int(controller.robot.n), controller.config.dt, reference_lag=reference_lag
    )


def plan_controller(controller: QPController, limits: JointLimits) -> QPController:
    """``controller`` itself, or one like it under the reduced ``limits`` (the plan's QP)."""
    if limits is controller.limits:
        return controller
    from ..config import LimitsOverride
    from ..controller import QPController

    override = LimitsOverride(
        q_min=limits.q_min.tolist(),
        q_max=limits.q_max.tolist(),
        v_max=limits.v_max.tolist(),
        a_max=limits.a_max.tolist(),
        j_max=None if limits.j_max is None else limits.j_max.tolist(),
    )
    config = controller.config.model_copy(update={"limits": override})
    return QPController(controller.robot, config)


class LagIdentifier:
    """Recursive least squares of ``T_j`` from measured and commanded joint positions.

    Parameters
    ----------
    n : int
        Number of joints.
    dt : float
        Sample period [s], ``> 0``.
    forgetting : float
        ``λ`` in ``(0, 1]`` (1: plain least squares).
    initial : float
        The estimate before any data [s].
    covariance : float
        ``P_0`` [s²/rad², the inverse square of the regressor], ``> 0``: the prior weighs ``1/P_0``.

    Notes
    -----
    Call :meth:`update` once per sample with ``q_cmd`` and ``q_meas`` (n,) [rad]; the
    regression of sample ``k`` (module doc) uses the central difference around it, so it is
    made one call later. A joint that does not move (``φ = 0``) keeps its estimate.
    """

    def __init__(
        self,
        n: int,
        dt: float,
        *,
        forgetting: float = 1.0,
        initial: float = 0.0,
        covariance: float = 1e3,
    ) -> None:
        self.dt = check_scalar("dt", dt, low=0.0, low_open=True)
        self.forgetting = check_scalar("forgetting", forgetting, low=0.0, high=1.0, low_open=True)
        self.estimate = np.full(n, check_scalar("initial", initial, low=0.0))
        self.P = np.full(n, check_scalar("covariance", covariance, low=0.0, low_open=True))
        self._prev: tuple[np.ndarray, np.ndarray] | None = None  # (q_cmd, q_meas) at k
        self._prev2: np.ndarray | None = None  # q_meas at k − 1
        self.n = n
        self.samples = 0

    def update(self, q_cmd: np.ndarray, q_meas: np.ndarray) -> np.ndarray:
        """Add one sample; return the estimate ``T̂`` (n,) [s]."""
        q_cmd = np.asarray(q_cmd, dtype=float)
        q_meas = np.asarray(q_meas, dtype=float)
        for name, arr in (("q_cmd", q_cmd), ("q_meas", q_meas)):
            if arr.shape != (self.n,) or not np.all(np.isfinite(arr)):
                raise InvalidInputError(
                    f"{name} must be {self.n} finite joint positions [rad], got {arr!r}"
                )
        if self._prev is not None and self._prev2 is not None:
            q_c, q_a = self._prev
            phi = (q_meas - self._prev2) / (2.0 * self.dt)
            r = q_c - q_a
            lam, P = self.forgetting, self.P
            g = P * phi / (lam + phi * phi * P)
            self.estimate = self.estimate + g * (r - phi * self.estimate)
            self.P = (P - g * phi * P) / lam
            self.samples += 1
        self._prev2 = None if self._prev is None else self._prev[1]
        self._prev = (q_cmd.copy(), q_meas.copy())
        return self.estimate.copy()

    @property
    def time_constants(self) -> np.ndarray:
        """``T̂`` (n,) [s], clipped to ``>= 0``."""
        return np.maximum(self.estimate, 0.0)
