r"""Per-step IK controllers: the damped task-priority QP and its closed-form reference.

Both controllers share one interface, ``step(q, v_prev, u, z=None) -> StepResult``:

* ``q`` — joint position the command integrates from [rad] (the commanded position of a
  position-controlled arm);
* ``v_prev`` — previous command [rad/s];
* ``u`` — task-space velocity command [m/s] (for example ``ẋ_d + K (x_d − x̂)``);
* ``z`` — secondary joint velocity [rad/s]; ``None`` means ``z = k ∇w(q)`` with
  ``k = config.nullspace_gain``.

:class:`QPController` solves the QP of :mod:`qpik.qp` under the never-empty joint box of
:mod:`qpik.bounds` and never returns a command outside that box or a non-finite one. If the solver
fails (raises, reports failure, returns NaN or a point outside the box), it falls back to the
closed-form step scaled uniformly into the box about the box point nearest zero,
``v = c + α (v_dls − c)`` with the largest ``α ∈ [0, 1]`` that fits, and says so in the status.
:class:`DLSController` is the unbounded closed-form reference path.

Unreachable commands
--------------------
Both controllers flag a step whose task command no joint motion can serve, to first order,
within the position limits (:func:`task_progress_ratio`): the commanded direction ``u`` is
(nearly) orthogonal to ``J P`` where ``P`` frees every joint not pressed against a position
limit. That is the first-order optimality condition of ``min ‖x_d − x(q)‖`` over the joint
range, so in the closed loop (``u = K (x_d − x̂)``) the flag comes up when the arm has
converged to the closest reachable point of a target it cannot reach (stretched toward it, or
blocked by a position limit) — or is stuck on a singular saddle (fully stretched with the target
on its axis, ``k = 0``). The command stays finite and inside the box; only the status changes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import Enum

import numpy as np

from ._validation import check_matrix, check_scalar, check_vector
from .bounds import JointBox, joint_box
from .config import ControllerConfig
from .dls import _dls
from .errors import InvalidInputError
from .qp import strict_stage1_qp, strict_stage2_qp, weighted_qp
from .robots.chain import DHChain
from .robots.limits import JointLimits
from .solvers import QP, QPSolver, make_solver

#: a solution component is "at a bound" within this distance [rad/s]
ACTIVE_TOL = 1e-9
#: a solver point farther than this outside the box counts as a solver failure [rad/s]
BOX_VIOLATION_TOL = 1e-6
#: a step is "unreachable" when ``task_progress_ratio`` is below this [1] (see module doc)
UNREACHABLE_RATIO = 1e-2
#: largest distance to a position limit at which a joint counts as pressed against it [rad]
PRESSED_TOL = 1e-6


class StepStatus(Enum):
    """Outcome of one control step (none of them is an error)."""

    OPTIMAL = "optimal"  #: QP solved, no joint bound active, task not scaled
    BOUND_LIMITED = "bound_limited"  #: QP solved with a joint bound active or task scaled
    #: a solver failed; a substitute inside the box was used: the closed form scaled into the
    #: box, or (strict form, only stage 2 failed) stage 1's solution. ``message`` says which.
    FALLBACK = "fallback"
    #: solved (no fallback), but the task command is not achievable from here to first order
    #: within the position limits (module doc); takes precedence over BOUND_LIMITED/OPTIMAL
    UNREACHABLE = "unreachable"


@dataclass(frozen=True)
class StepResult:
    """Result of one control step.

    Attributes
    ----------
    v : (n,) array
        Joint-velocity command [rad/s], finite and inside ``box``.
    status : StepStatus
    box : JointBox
        The joint box of this step.
    active : (n,) bool array
        Joints at a box edge.
    scale : float
        Task-scaling variable ``s`` in ``[0, 1]`` (1 when ``u_scalable`` is not used).
    x : (3,) array
        End-effector position at ``q`` [m].
    w : float
        Manipulability at ``q`` [m³].
    solve_time : float
        Wall time of the whole step [s].
    message : str
        Solver message when the fallback was used.
    unreachable : bool
        The task command is not achievable to first order within the position limits (module
        doc). Also set on FALLBACK steps, whose status does not show it.
    """

    v: np.ndarray
    status: StepStatus
    box: JointBox
    active: np.ndarray
    scale: float
    x: np.ndarray
    w: float
    solve_time: float
    message: str = ""
    unreachable: bool = False


def scale_into_box(v: np.ndarray, box: JointBox) -> np.ndarray:
    """``c + α (v − c)``, ``c`` the box point nearest 0, ``α ∈ [0, 1]`` largest that fits.

    A non-finite ``v`` gives ``c`` (brake toward rest as fast as the box allows).
    """
    c = box.clip(np.zeros_like(v))
    if not np.all(np.isfinite(v)):
        return c
    d = v - c
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(d > 0, (box.hi - c) / d, np.where(d < 0, (box.lo - c) / d, np.inf))
    alpha = float(min(1.0, np.min(room))) if room.size else 1.0
    return box.clip(c + max(alpha, 0.0) * d)


def task_progress_ratio(
    jac: np.ndarray,
    u: np.ndarray,
    q: np.ndarray,
    limits: JointLimits,
    dt: float,
) -> float:
    r"""How much of the task command ``u`` the joints can serve, to first order, in ``[0, 1]``.

    .. math::

        \rho = \frac{\|P\,J^T u\|}{\|J\|_F\,\|u\|},

    ``P`` zeroing the joints pressed against a position limit in the direction ``Jᵀu`` asks for
    (within ``min(a_max dt², PRESSED_TOL)`` of ``q_max`` and ``(Jᵀu)_i > 0``, or of ``q_min``
    and ``< 0``; beyond a limit counts as pressed). The braking bound lets a joint pushed
    outward land on its limit exactly (to rounding), so the margin only absorbs rounding and
    slow final approaches. ``ρ = 1`` for ``u = 0``; ``ρ = 0`` when
    ``J = 0``. ``ρ`` is the cosine-like measure of the best first-order descent of
    ``‖u − J v‖`` over the free joints; ``ρ → 0`` at a stationary point of the task error.
    """
    nu = float(np.linalg.norm(u))
    if nu == 0.0:
        return 1.0
    nj = float(np.linalg.norm(jac))
    if nj == 0.0:
        return 0.0
    g = jac.T @ u
    quantum = np.minimum(limits.a_max * dt * dt, PRESSED_TOL)
    pressed = ((g > 0.0) & (q >= limits.q_max - quantum)) | (
        (g < 0.0) & (q <= limits.q_min + quantum)
    )
    g = np.where(pressed, 0.0, g)
    return float(np.linalg.norm(g)) / (nj * nu)


class _Base:
    def __init__(self, robot: DHChain, config: ControllerConfig | None = None) -> None:
        if config is None:
            config = ControllerConfig()
        if not isinstance(config, ControllerConfig):
            raise InvalidInputError(
                f"config must be a ControllerConfig, got {type(config).__name__}"
            )
        self.robot = robot
        self.config = config
        self.limits: JointLimits = (
            config.limits.apply(robot.limits) if config.limits is not None else robot.limits
        )
        self.n = robot.n

    def _inputs(
        self,
        q: object,
        v_prev: object,
        u: object,
        z: object,
        damping: float | None,
        nullspace_gain: float | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, float, float]:
        q = check_vector("q", q, self.n)
        v_prev = check_vector("v_prev", v_prev, self.n)
        u = check_vector("u", u, 3)
        z = None if z is None else check_vector("z", z, self.n)
        lam = self.config.damping if damping is None else check_scalar("damping", damping, low=0)
        k = (
            self.config.nullspace_gain
            if nullspace_gain is None
            else check_scalar("nullspace_gain", nullspace_gain, low=0)
        )
        return q, v_prev, u, z, lam, k

    def _kinematics(
        self, q: np.ndarray, need_grad: bool
    ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray | None]:
        if need_grad:
            return self.robot.kinematics(q)
        x, jac = self.robot.position_and_jacobian(q)
        return x, jac, float("nan"), None

    def _unreachable(self, jac: np.ndarray, u: np.ndarray, q: np.ndarray) -> bool:
        ratio = task_progress_ratio(jac, u, q, self.limits, self.config.dt)
        return ratio < UNREACHABLE_RATIO


class DLSController(_Base):
    """Closed-form reference: ``v = dls_step(J, u, λ, z)``, no bounds (docs/design.md §3)."""

    def __init__(self, robot: DHChain, config: ControllerConfig | None = None) -> None:
        super().__init__(robot, config)
        from .hotpath import dls_hot_path  # the compiled step, when it applies (qpik.hotpath)

        self._hot = dls_hot_path(self)

    def reset(self) -> None:
        """No internal state; present for interface parity."""

    def step(
        self,
        q: object,
        v_prev: object,
        u: object,
        z: object | None = None,
        *,
        damping: float | None = None,
        nullspace_gain: float | None = None,
        **_ignored: object,
    ) -> StepResult:
        """One closed-form step; see the module docstring for the arguments."""
        if self._hot is not None:
            res = self._hot.step(q, v_prev, u, z, None, damping, nullspace_gain)
            if res is not None:
                return res
        t0 = time.perf_counter()
        q, v_prev, u, z, lam, k = self._inputs(q, v_prev, u, z, damping, nullspace_gain)
        x, jac, w, grad = self.robot.kinematics(q)
        if z is None:
            z = k * grad
        v = _dls(jac, u, lam, z)
        box = JointBox.unbounded(self.n)
        unreachable = self._unreachable(jac, u, q)
        return StepResult(
            v,
            StepStatus.UNREACHABLE if unreachable else StepStatus.OPTIMAL,
            box,
            np.zeros(self.n, bool),
            1.0,
            x,
            w,
            time.perf_counter() - t0,
            unreachable=unreachable,
        )


class QPController(_Base):
    """Damped task-priority QP under the never-empty joint box (docs/design.md §4–§5).

    Parameters
    ----------
    robot : DHChain
        The arm (any object with ``n``, ``limits``, ``kinematics(q)``).
    config : ControllerConfig
        Damping [m], null-space gain, solver name, priority, ``dt`` [s], limit overrides...
    """

    def __init__(self, robot: DHChain, config: ControllerConfig | None = None) -> None:
        super().__init__(robot, config)
        cfg = self.config
        self.solver: QPSolver = make_solver(cfg.solver, cfg.solver_options, fast=cfg.fast_path)
        self._stage2: QPSolver | None = (
            make_solver(cfg.solver, cfg.solver_options, fast=cfg.fast_path)
            if cfg.priority == "strict"
            else None
        )
        from .hotpath import qp_hot_path  # the fused step, when it applies (qpik.hotpath)

        self._hot = qp_hot_path(self)

    def reset(self) -> None:
        """Forget the solver workspaces and warm starts."""
        self.solver.reset()
        if self._stage2 is not None:
            self._stage2.reset()
        if self._hot is not None:
            self._hot.reset()

    def box(self, q: np.ndarray, v_prev: np.ndarray, a_prev: np.ndarray | None = None) -> JointBox:
        """The joint box this controller would use at ``(q, v_prev)``."""
        return joint_box(q, v_prev, self.config.dt, self.limits, a_prev, self.config.use_jerk)

    def step(
        self,
        q: object,
        v_prev: object,
        u: object,
        z: object | None = None,
        *,
        a_prev: object | None = None,
        G: object | None = None,
        h: object | None = None,
        u_scalable: object | None = None,
        W: object | None = None,
        damping: float | None = None,
        nullspace_gain: float | None = None,
    ) -> StepResult:
        """One control step.

        Parameters
        ----------
        q, v_prev, u, z
            See the module docstring. Shapes ``(n,)``, ``(n,)``, ``(3,)``, ``(n,)``.
        a_prev : (n,) array, optional
            Previous acceleration [rad/s²] for the jerk bound (``config.use_jerk``).
        G, h : (p, n) and (p,) arrays, optional
            Extra task-space rows ``G v <= h`` (e.g. a corridor around a line).
        u_scalable : (3,) array, optional
            Feed-forward task velocity [m/s] multiplied by the scale variable ``s ∈ [0, 1]``.
        W : (3, 3) array, optional
            Symmetric positive semi-definite task weight (weighted form).
        damping, nullspace_gain : float, optional
            Per-step overrides of ``λ`` [m] and ``k`` (e.g. the paper's handover interpolation).

        Returns
        -------
        StepResult
        """
        hot = self._hot
        if hot is not None and G is None and h is None and u_scalable is None and W is None:
            res = hot.step(q, v_prev, u, z, a_prev, damping, nullspace_gain)
            if res is not None:
                return res
        t0 = time.perf_counter()
        q, v_prev, u, z, lam, k = self._inputs(q, v_prev, u, z, damping, nullspace_gain)
        n = self.n
        a_prev = None if a_prev is None else check_vector("a_prev", a_prev, n)
        if (G is None) != (h is None):
            raise InvalidInputError("G and h must be given together")
        if G is not None:
            G = check_matrix("G", G, (None, n))
            h = check_vector("h", h, G.shape[0])
        u_s = None if u_scalable is None else check_vector("u_scalable", u_scalable, 3)
        if W is not None:
            W = check_matrix("W", W, (3, 3))
            if not np.allclose(W, W.T) or np.min(np.linalg.eigvalsh(W)) < -1e-12:
                raise InvalidInputError("W must be symmetric positive semi-definite")

        x, jac, w, grad = self.robot.kinematics(q)
        if z is None:
            z = k * grad
        box = self.box(q, v_prev, a_prev)
        v, scale, message, fallback = self._solve(jac, u, z, lam, box, G, h, u_s, W)  # type: ignore[arg-type]
        if v is None:
            # The feed-forward u_s is not applied by the fallback: report s = 0 so that a path
            # clock driven by s (motion cold start) waits while the feedback holds the arm.
            v = scale_into_box(_dls(jac, u, lam, z), box)
            scale = 1.0 if u_s is None else 0.0
            fallback = True
        else:
            v = box.clip(v)
        unreachable = self._unreachable(jac, u if u_s is None else u + u_s, q)
        active = (v <= box.lo + ACTIVE_TOL) | (v >= box.hi - ACTIVE_TOL)
        if fallback:
            status = StepStatus.FALLBACK
        elif unreachable:
            status = StepStatus.UNREACHABLE
        elif active.any() or scale < 1.0 - 1e-9:
            status = StepStatus.BOUND_LIMITED
        else:
            status = StepStatus.OPTIMAL
        return StepResult(
            v, status, box, active, scale, x, w, time.perf_counter() - t0, message, unreachable
        )

    # ----------------------------------------------------------------- internals
    def _run(self, solver: QPSolver, qp: QP) -> tuple[np.ndarray | None, str]:
        try:
            out = solver.solve(qp)
        except Exception as exc:
            solver.reset()
            return None, f"{solver.name} raised {type(exc).__name__}: {exc}"
        x = out.x
        if not out.found or x is None:
            return None, out.message or f"{solver.name}: no solution"
        x = np.asarray(x, dtype=float)
        if x.shape != (qp.n,) or not np.all(np.isfinite(x)):
            solver.reset()
            return None, f"{solver.name} returned a non-finite or mis-shaped point"
        if np.any(x < qp.lb - BOX_VIOLATION_TOL) or np.any(x > qp.ub + BOX_VIOLATION_TOL):
            solver.reset()
            return None, f"{solver.name} returned a point outside the box"
        return x, ""

    def _solve(
        self,
        jac: np.ndarray,
        u: np.ndarray,
        z: np.ndarray,
        lam: float,
        box: JointBox,
        G: np.ndarray | None,
        h: np.ndarray | None,
        u_s: np.ndarray | None,
        W: np.ndarray | None,
    ) -> tuple[np.ndarray | None, float, str, bool]:
        """``(v, s, message, stage1_only)``; ``v`` None when the closed-form fallback is due."""
        n = self.n
        cfg = self.config
        s = 1.0
        if u_s is None:
            x, msg = self._solve_priority(jac, u, z, lam, box, G, h, W)
        else:
            # Task scaling: first the full feed-forward (s = 1). If that leaves a bound active,
            # solve the scaled QP with a nearly undamped task (ε = strict_regularization, z kept
            # as a tie-breaker) so that s drops to what the box allows while the achieved task
            # velocity keeps the commanded direction.
            x, msg = self._solve_priority(jac, u + u_s, z, lam, box, G, h, W)
            active = x is not None and bool(
                np.any((x <= box.lo + ACTIVE_TOL) | (x >= box.hi - ACTIVE_TOL))
            )
            if active:
                eps = max(cfg.strict_regularization, 1e-7)
                qp = weighted_qp(
                    jac,
                    u,
                    z,
                    eps,
                    box,
                    W=W,
                    G=G,
                    h=h,
                    u_scalable=u_s,
                    scale_weight=cfg.scale_weight,
                )
                xs, msg = self._run(self.solver, qp)
                if xs is None:
                    return None, 1.0, msg, True
                x, s = xs[:n], float(np.clip(xs[n], 0.0, 1.0))
        # a message with a solution means the strict form's stage 2 failed (stage 1 kept)
        return x, s, msg, x is not None and bool(msg)

    def _solve_priority(
        self,
        jac: np.ndarray,
        u: np.ndarray,
        z: np.ndarray,
        lam: float,
        box: JointBox,
        G: np.ndarray | None,
        h: np.ndarray | None,
        W: np.ndarray | None,
    ) -> tuple[np.ndarray | None, str]:
        cfg = self.config
        if cfg.priority == "weighted":
            return self._run(self.solver, weighted_qp(jac, u, z, lam, box, W=W, G=G, h=h))
        # strict: stage 1 the task only, stage 2 the secondary objective at stage 1's task velocity
        v1, msg = self._run(
            self.solver, strict_stage1_qp(jac, u, box, cfg.strict_regularization, W=W, G=G, h=h)
        )
        if v1 is None:
            return None, msg
        tol = 1e-9 + 1e-9 * float(np.linalg.norm(u))
        assert self._stage2 is not None
        v2, msg = self._run(
            self._stage2, strict_stage2_qp(jac, jac @ v1, z, box, tolerance=tol, G=G, h=h)
        )
        if v2 is None:
            return v1, f"strict stage 2 failed, stage 1 solution used: {msg}"
        return v2, ""
