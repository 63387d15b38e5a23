r"""How far the MuJoCo plant's measured motion can exceed the bounds its commands obey.

Measured motion and its margin over the bounds
----------------------------------------------
``qvel`` (and MuJoCo's ``qacc``) of the controlled joints are exposed at every sample. Frozen
at a configuration, without the velocity-dependent torques and with gravity compensated, the
servo is linear and time invariant from the command sequence ``v_k`` to the sampled velocity:
:math:`\dot q_k = \sum_{j \ge 0} G_j v_{k-1-j}` with :math:`\sum_j G_j = I` (unit DC gain),
and the same kernel maps the command increments :math:`\Delta v_k` to the increments of
:math:`\dot q`. Hence, per joint ``i``, whenever the commands satisfy the box of
:mod:`qpik.bounds`,

.. math::

    |\dot q_{k,i}| \le \sum_l \Gamma_{il}\, v_{max,l}, \qquad
    \frac{|\dot q_{k+1,i} - \dot q_{k,i}|}{dt} \le \sum_l \Gamma_{il}\, a_{max,l}, \qquad
    \Gamma = \sum_{j \ge 0} |G_j| \;(\text{elementwise}).

For an uncoupled joint the kernel is non-negative (a first-order lag, or a critically or
over-damped pair of poles), so :math:`\Gamma = I` and the measured motion stays inside the
bounds exactly, as on the kinematic plant (the convex-average argument of :mod:`qpik.sim.plant`).
The inertial coupling of the links makes the off-diagonal :math:`|G_j|` non-zero: that is the
main margin. :meth:`MujocoPlant.servo_peak_gain` measures :math:`\Gamma` on the actual model
(a small command pulse per joint through MuJoCo's own integrator). Two first-order terms the
frozen model leaves out are added by :meth:`MujocoPlant.measured_bounds`:

* the Coriolis and centrifugal torques :math:`c(q, \dot q)`, which act like a ctrl offset
  :math:`-c/K` (:meth:`MujocoPlant.command_offsets`) and so add their equivalent velocity
  offsets to ``v_max`` and ``a_max``;
* the change of the inertia within a servo's memory :math:`\tau` (a servo that has built up
  lag with a larger inertia releases it faster once the inertia drops), a relative growth
  :math:`\rho = \max_k \tau\,|d \ln M_{jj}/dt|` (:meth:`MujocoPlant.inertia_variation`).

Measured on the paper arm with the commands at their bounds (``experiments/mujoco_plant.py``):
velocity servos, ``|qvel|`` up to 1.7 % over ``v_max`` and its difference up to 23 % over
``a_max`` (joint 3, pushed by joint 2); position servos, 0.05 % and 1.5 %. MuJoCo's
instantaneous ``qacc`` right after a command step can exceed ``a_max`` by up to
:math:`(dt/T)/(1 - e^{-dt/T}) - 1` (10 % at dt = 1 ms, T = 5 ms) even for one joint: only its
average over the period (the finite difference above) is bounded by ``a_max``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..._validation import check_vector
from ...errors import InvalidInputError
from .servo import advance

if TYPE_CHECKING:  # pragma: no cover
    from ...robots.limits import JointLimits


class ServoMargins:
    """The servo-margin analysis of :class:`~qpik.sim.plants.MujocoPlant` (module doc).

    Uses the plant's ``n``, ``dt``, ``substeps``, ``actuator``, ``model``, ``chain`` and
    ``servo``; every method runs on scratch ``MjData``, so the plant's state is unchanged.
    """

    n: int
    dt: float
    substeps: int
    actuator: str
    model: Any
    chain: Any
    servo: Any
    _mj: Any

    def servo_peak_gain(
        self, q: object, *, duration: float = 0.25, amplitude: float = 1e-3
    ) -> np.ndarray:
        r"""Peak-to-peak gain :math:`\Gamma` (n, n) of the servo linearised at rest at ``q``.

        Column ``l``: the sampled ``qvel`` response to a command pulse ``amplitude`` [rad/s]
        on joint ``l`` for one period, minus the response to no command, summed in absolute
        value over ``duration`` [s] and divided by the amplitude (module doc). Runs on a
        scratch copy of the state; the plant's state is unchanged.
        """
        q = check_vector("q", q, self.n)
        steps = max(1, math.ceil(duration / self.dt))
        rest = self._pulse_response(q, np.zeros(self.n), steps)
        gamma = np.empty((self.n, self.n))
        for col in range(self.n):
            e = np.zeros(self.n)
            e[col] = amplitude
            g = (self._pulse_response(q, e, steps) - rest) / amplitude
            gamma[:, col] = np.sum(np.abs(g), axis=0)
        return gamma

    def _pulse_response(self, q: np.ndarray, pulse: np.ndarray, steps: int) -> np.ndarray:
        mj, m = self._mj, self.model
        d = mj.MjData(m)
        d.qpos[self.chain.qpos] = q
        q_cmd = q.copy()
        d.ctrl[self.servo.actuator] = self.servo.gear * q if self.actuator == "position" else 0.0
        mj.mj_forward(m, d)
        out = np.empty((steps, self.n))
        zero = np.zeros(self.n)
        for k in range(steps):
            v = pulse if k == 0 else zero
            advance(mj, m, d, self.servo, q_cmd, v, self.substeps)
            q_cmd = q_cmd + v * self.dt
            out[k] = d.qvel[self.chain.dof]
        return out

    def velocity_torques(self, q: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        r"""Coriolis and centrifugal torques :math:`c(q, \dot q)` (N, n) [N·m] on the
        controlled joints at samples ``q``, ``qvel`` (N, n): MuJoCo's ``qfrc_bias`` at
        ``(q, qvel)`` minus it at ``(q, 0)`` (the gravity part)."""
        mj, m = self._mj, self.model
        d = mj.MjData(m)
        dof = self.chain.dof
        out = []
        for qk, vk in zip(np.atleast_2d(q), np.atleast_2d(qvel), strict=True):
            d.qpos[self.chain.qpos] = qk
            mj.mj_fwdPosition(m, d)
            d.qvel[dof] = vk
            mj.mj_fwdVelocity(m, d)
            moving = d.qfrc_bias[dof].copy()
            d.qvel[:] = 0.0
            mj.mj_fwdVelocity(m, d)
            out.append(moving - d.qfrc_bias[dof])
        return np.array(out)

    def joint_inertias(self, q: np.ndarray) -> np.ndarray:
        """Diagonal joint-space inertia :math:`M_{jj}(q)` (N, n) [kg·m²] at samples ``q``."""
        mj, m = self._mj, self.model
        d = mj.MjData(m)
        e, res = np.zeros(m.nv), np.zeros(m.nv)
        out = np.empty((np.atleast_2d(q).shape[0], self.n))
        for k, qk in enumerate(np.atleast_2d(q)):
            d.qpos[self.chain.qpos] = qk
            mj.mj_fwdPosition(m, d)
            for i, dof in enumerate(self.chain.dof):
                e[:] = 0.0
                e[dof] = 1.0
                mj.mj_mulM(m, d, res, e)
                out[k, i] = res[dof]
        return out

    def lag_matrix(self, q: np.ndarray) -> np.ndarray:
        r"""The velocity servos' lag as a matrix :math:`\mathcal T(q) = (g^2 k_v)^{-1} M(q)`
        (n, n) [s] at ``q`` (n,) [rad]: with gravity compensated and the velocity torques left
        out, :math:`M \ddot q = g^2 k_v (v - \dot q)` is :math:`\mathcal T \ddot q + \dot q
        = v`, a first-order lag coupled through the inertia (its diagonal is
        :attr:`time_constants` at ``qpos0``). :mod:`qpik.motion.actuator` takes it.

        Raises
        ------
        InvalidInputError
            Position servos (a second-order response, not a first-order lag).
        """
        if self.actuator != "velocity":
            raise InvalidInputError(
                "lag_matrix: position servos respond as a second-order system, not a "
                "first-order lag; use actuator = 'velocity' or give the lags [s]"
            )
        mj, m = self._mj, self.model
        d = self.__dict__.get("_lag_data")
        if d is None:  # a scratch state of its own (the plant's data is the simulation's)
            d = self.__dict__["_lag_data"] = mj.MjData(m)
        d.qpos[self.chain.qpos] = np.asarray(q, dtype=float)
        mj.mj_fwdPosition(m, d)
        e, res = np.zeros(m.nv), np.zeros(m.nv)
        M = np.empty((self.n, self.n))
        for i, dof in enumerate(self.chain.dof):
            e[:] = 0.0
            e[dof] = 1.0
            mj.mj_mulM(m, d, res, e)
            M[:, i] = res[self.chain.dof]
        return M / (self.servo.gear**2 * self.servo.kv)[:, None]

    def command_offsets(self, q: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        r"""Equivalent velocity-command offsets ``e`` (N, n) [rad/s] of the Coriolis and
        centrifugal torques, which the linear servo model leaves out (module doc).

        A torque :math:`c` on a joint with servo stiffness :math:`K = g^2 k` acts like a ctrl
        offset :math:`-c/K`: for a velocity servo a velocity offset
        :math:`e_k = -c_k / (g^2 k_v)`; for a position servo a position offset whose
        differences are the velocity offset, :math:`e_k = -(c_{k+1} - c_k)/(g^2 k_p\,dt)`.
        """
        c = self.velocity_torques(q, qvel)
        g2 = self.servo.gear**2
        if self.actuator == "velocity":
            return -c / (g2 * self.servo.kv)
        return -np.diff(c, axis=0) / (g2 * self.servo.kp * self.dt)

    def inertia_variation(self, q: np.ndarray) -> np.ndarray:
        r"""``ρ`` (n,) [1]: :math:`\max_k \tau_{j,k}\,|\Delta \ln M_{jj,k}|/dt` over samples
        ``q`` (N, n), the first-order change of a servo's response while its inertia changes
        within its memory :math:`\tau` (velocity: :math:`M_{jj}/(g^2 k_v)`, position:
        :math:`\sqrt{M_{jj}/(g^2 k_p)}`) (module doc)."""
        m = self.joint_inertias(q)
        g2 = self.servo.gear**2
        if self.actuator == "velocity":
            tau = m / (g2 * self.servo.kv)
        else:
            tau = np.sqrt(m / (g2 * self.servo.kp))
        if m.shape[0] < 2:
            return np.zeros(self.n)
        rate = np.abs(np.diff(np.log(m), axis=0)) / self.dt
        return np.max(tau[1:] * rate, axis=0)

    def measured_bounds(
        self,
        limits: JointLimits,
        q: np.ndarray,
        qvel: np.ndarray,
        *,
        configurations: int = 6,
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""``(v_bound, a_bound)`` (n,): bounds on the measured ``|qvel|`` [rad/s] and on its
        finite difference at ``dt`` [rad/s²] over a run whose commands obey ``limits``.

        .. math::

            v_{bound} = (1 + \rho) \odot \Gamma\,(v_{max} + \max_k |e_k|), \qquad
            a_{bound} = (1 + \rho) \odot \Gamma\,(a_{max} + \max_k |e_{k+1} - e_k| / dt),

        with :math:`\Gamma` the elementwise largest :meth:`servo_peak_gain` at
        ``configurations`` evenly spaced samples of the run's joint positions ``q`` (N, n),
        ``e`` the :meth:`command_offsets` and ``ρ`` the :meth:`inertia_variation` of the
        run's samples ``q``, ``qvel`` (N, n). See the module doc.
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        pick = np.unique(np.linspace(0, q.shape[0] - 1, max(configurations, 1)).round())
        gamma = np.max([self.servo_peak_gain(q[int(i)]) for i in pick], axis=0)
        e = self.command_offsets(q, qvel)
        r_v = np.max(np.abs(e), axis=0)
        r_a = np.max(np.abs(np.diff(e, axis=0)), axis=0) / self.dt if e.shape[0] > 1 else 0.0
        grow = 1.0 + self.inertia_variation(q)
        return grow * (gamma @ (limits.v_max + r_v)), grow * (gamma @ (limits.a_max + r_a))
