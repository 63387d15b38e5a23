r"""The MuJoCo plant: qpik's joint-velocity commands drive a rigid-body arm through servos.

:class:`MujocoPlant` implements the :class:`~qpik.plant.Plant` protocol of the kinematic
plant, so every method and experiment runs on either (``[plant] kind = "mujoco"``).

Model
-----
The arm is a DH chain turned into MJCF by :func:`qpik.robots.mjcf.to_mjcf` (capsule links of
aluminium, masses and inertias from the geometry), a :class:`~qpik.plants.MujocoRobot`, or a
user's MJCF file. The plant parses its own copy (``MjSpec``) and sets the physics step
``h = dt / substeps`` on it; the caller's objects are never changed.

Servos
------
Each controlled joint has one servo actuator (decentralised joint control, the common
architecture of arm controllers). A joint that already has one in the model keeps it (its kind
must match ``actuator``; a velocity servo is ``τ = k_v (u − q̇)``, a position servo
``τ = k_p (u − q) − k_v q̇``, MuJoCo's ``<velocity>`` and ``<position>``); qpik adds one to a
joint that has none, with gains designed from the time constant ``T``
(``servo_time_constant``, default the paper's actuator lag, 5 ms) and the largest joint
inertia :math:`\bar M = \max_j M_{jj}` (MuJoCo's joint-space inertia incl. armature, at the
reference configuration ``qpos0``), the same gains on every joint:

* velocity: :math:`k_v = \bar M/T`. For one joint, :math:`M \ddot q = k_v (v - \dot q)` is
  :math:`T_j \ddot q + \dot q = v` with :math:`T_j = M_{jj}/k_v \le T`, i.e. the paper's
  first-order lag :math:`T \dot q + q = q_{cmd}` (DESIGN.md §7) on the heaviest joint, a
  faster one on the lighter joints, now on the coupled, configuration-dependent dynamics;
* position: :math:`k_v = 4 \bar M/T`, :math:`k_p = 4 \bar M/T^2` (a double pole at
  :math:`-2/T` on the heaviest joint, over-damped on the others). A ramp is then followed with
  the lag :math:`k_v/k_p = T` on every joint, the paper's lag again, so the estimator's model
  (first-order lag ``T``) is right in steady motion. (With both poles at :math:`-1/T` the ramp
  lag would be :math:`2T`: measured on the default scenario, 0.10 mm RMS tracking error
  against 0.04 mm, because the estimator's bias filter cannot follow a model error that turns
  with the ellipse.)

Why one gain for all joints: with :math:`k_{v,j} = M_{jj}/T` per joint the light distal joints
are too soft against the reaction torques :math:`M_{jl} \ddot q_l` of the proximal ones
(measured on the paper arm at 0.3 rad/s on every joint: 23 mrad of lag on the last joint, and
a coupling gain :math:`\sum_l \Gamma_{5l}` of 7.4, see below, against 1.1 with one gain).

Commands: with velocity servos ``ctrl = v`` held over the period; with position servos the
plant integrates :math:`q_{cmd} \mathrel{+}= v\,dt` and sends the ramp sampled at each substep's
midpoint, :math:`q_{cmd,k} + v (r + ½) h`, so the commanded position is the same ramp the
kinematic plant integrates. A joint transmission with ``gear`` g gets ``g·ctrl``.

Gravity compensation
--------------------
A velocity servo under gravity sags: the steady velocity error is :math:`\tau_g / k_v`, about
0.3 rad/s on the paper arm's shoulder with the gains above. Real arm controllers add the
model's gravity torque as a feed-forward, so by default (``gravity_compensation=True``) the
plant sets MuJoCo's ``gravcomp = 1`` on every body: an exact force at each body's centre of
mass, recomputed at every physics step. ``False`` leaves the sag in (the task-space feedback
and the estimator's bias then absorb it); ``gravity=False`` switches gravity off altogether.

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
bounds exactly, as on the kinematic plant (the convex-average argument of :mod:`qpik.plant`).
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

Sensor: :math:`x_{meas} = x_{site} + \mathcal N(0, \sigma^2 I_3)` from the caller's
``np.random.Generator``, as on the kinematic plant.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import check_scalar, check_vector
from ..errors import InvalidInputError
from ..robots.chain import DHChain
from ..robots.mjcf import EE_SITE, joint_names, to_mjcf
from .model import Chain, MjcfSource, MujocoRobot, compile_spec, find_chain, import_mujoco

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

    from ..robots.limits import JointLimits

ACTUATORS = ("velocity", "position")
SERVO_PREFIX = "qpik_servo_"  # name prefix of the actuators qpik adds


@dataclass(frozen=True)
class Servo:
    """The servo of each controlled joint (all arrays (n,)).

    ``kind`` ``"velocity"`` or ``"position"``; ``actuator`` MuJoCo actuator ids; ``kv``
    [N·m·s/rad] and ``kp`` [N·m/rad] (zeros for a velocity servo); ``gear`` [1]; ``added``
    True where qpik added the actuator; ``time_constant`` [s] at ``qpos0``: ``M_jj/k_v``
    (velocity) or ``sqrt(M_jj/k_p)`` (position).
    """

    kind: str
    actuator: np.ndarray
    kv: np.ndarray
    kp: np.ndarray
    gear: np.ndarray
    added: np.ndarray
    time_constant: np.ndarray


def design_gains(inertia: np.ndarray, kind: str, time_constant: float) -> tuple[np.ndarray, ...]:
    r"""``(k_v, k_p)`` (n,) from joint inertias :math:`M_{jj}` [kg·m²] (module doc), with
    :math:`\bar M = \max_j M_{jj}`: velocity :math:`k_v = \bar M/T`, :math:`k_p = 0`;
    position :math:`k_v = 4\bar M/T`, :math:`k_p = 4\bar M/T^2`."""
    T = time_constant
    m = np.full_like(inertia, float(np.max(inertia)))
    if kind == "velocity":
        return m / T, np.zeros_like(m)
    return 4.0 * m / T, 4.0 * m / T**2


def joint_inertia(model: mujoco.MjModel, dofs: np.ndarray) -> np.ndarray:
    """Diagonal :math:`M_{jj}` [kg·m²] of the joint-space inertia at ``qpos0`` (``mj_mulM``)."""
    mj = import_mujoco()
    data = mj.MjData(model)
    mj.mj_forward(model, data)
    out = np.empty(len(dofs))
    e = np.zeros(model.nv)
    res = np.zeros(model.nv)
    for i, dof in enumerate(dofs):
        e[:] = 0.0
        e[dof] = 1.0
        mj.mj_mulM(model, data, res, e)
        out[i] = res[dof]
    return out


def _actuator_kind(model: mujoco.MjModel, a: int) -> tuple[str | None, float, float]:
    """``(kind, kv, kp)`` of actuator ``a``: a velocity or position servo, or ``None``."""
    mj = import_mujoco()
    gain, bias = model.actuator_gainprm[a], model.actuator_biasprm[a]
    plain = (
        int(model.actuator_dyntype[a]) == int(mj.mjtDyn.mjDYN_NONE)
        and int(model.actuator_gaintype[a]) == int(mj.mjtGain.mjGAIN_FIXED)
        and int(model.actuator_biastype[a]) == int(mj.mjtBias.mjBIAS_AFFINE)
        and bias[0] == 0.0
    )
    if plain and bias[1] == 0.0 and bias[2] < 0.0 and math.isclose(gain[0], -bias[2]):
        return "velocity", float(gain[0]), 0.0
    if plain and bias[1] < 0.0 and math.isclose(gain[0], -bias[1]) and bias[2] <= 0.0:
        return "position", float(-bias[2]), float(gain[0])
    return None, 0.0, 0.0


def joint_actuators(model: mujoco.MjModel, chain: Chain) -> list[int | None]:
    """The actuator id driving each controlled joint directly (``None``: none); more than one
    on a joint is an error."""
    mj = import_mujoco()
    joint_trn = int(mj.mjtTrn.mjTRN_JOINT)
    out: list[int | None] = []
    for name, j in zip(chain.joints, chain.jnt, strict=True):
        ids = [
            a
            for a in range(model.nu)
            if int(model.actuator_trntype[a]) == joint_trn and int(model.actuator_trnid[a, 0]) == j
        ]
        if len(ids) > 1:
            names = [model.actuator(a).name for a in ids]
            raise InvalidInputError(
                f"joint {name!r} is driven by {len(ids)} actuators {names}; the MuJoCo plant "
                "needs exactly one servo per controlled joint"
            )
        out.append(ids[0] if ids else None)
    return out


def _add_servo(spec: mujoco.MjSpec, joint: str, kind: str, kv: float, kp: float) -> None:
    mj = import_mujoco()
    act = spec.add_actuator()
    act.name = SERVO_PREFIX + joint
    act.trntype = mj.mjtTrn.mjTRN_JOINT
    act.target = joint
    act.biastype = mj.mjtBias.mjBIAS_AFFINE
    gain = np.zeros(len(act.gainprm))
    bias = np.zeros(len(act.biasprm))
    gain[0] = kv if kind == "velocity" else kp
    bias[1:3] = (0.0, -kv) if kind == "velocity" else (-kp, -kv)
    act.gainprm = gain
    act.biasprm = bias


class MujocoPlant:
    """A MuJoCo-simulated arm under joint-velocity commands (see the module doc).

    Parameters
    ----------
    source : DHChain, MujocoRobot, MjcfSource, str or Path
        The arm: a DH chain (MJCF from :func:`~qpik.robots.mjcf.to_mjcf`), a
        :class:`~qpik.plants.MujocoRobot` (its model, joints and site), or an MJCF file.
    dt : float
        Control period [s], ``> 0``.
    substeps : int
        Physics steps per control period (``h = dt / substeps``), ``>= 1``.
    actuator : {"velocity", "position"}
        Servo kind: ``ctrl`` is the joint velocity [rad/s] or position [rad].
    joint_names : sequence of str, optional
        Controlled joints of an MJCF file (default: every hinge joint up to ``site``). Must
        be omitted for a DH chain or a MujocoRobot (they name their own).
    site : str
        End-effector site of an MJCF file (default ``"ee"``).
    noise_std : float
        Sensor noise ``σ`` per axis [m], ``>= 0``.
    gravity : bool
        Keep the model's gravity (``False``: none).
    gravity_compensation : bool
        Cancel gravity on every body (MuJoCo ``gravcomp``), as a real controller's
        feed-forward does; see the module doc.
    servo_time_constant : float
        ``T`` [s], ``> 0``, of the servos qpik adds (module doc).
    kv, kp : float or (n,) sequence, optional
        Gains [N·m·s/rad], [N·m/rad] of the servos qpik adds, instead of the designed ones.
    """

    def __init__(
        self,
        source: DHChain | MujocoRobot | MjcfSource | str | Path,
        dt: float = 1e-3,
        substeps: int = 4,
        actuator: str = "velocity",
        *,
        joint_names: Sequence[str] | None = None,
        site: str = EE_SITE,
        noise_std: float = 5e-4,
        gravity: bool = True,
        gravity_compensation: bool = True,
        servo_time_constant: float = 5e-3,
        kv: float | Sequence[float] | None = None,
        kp: float | Sequence[float] | None = None,
    ) -> None:
        mj = import_mujoco()
        self._mj = mj
        self.dt = check_scalar("dt", dt, low=0.0, low_open=True)
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise InvalidInputError(f"substeps must be an integer >= 1, got {substeps!r}")
        self.substeps = int(substeps)
        if actuator not in ACTUATORS:
            raise InvalidInputError(f"actuator must be one of {ACTUATORS}, got {actuator!r}")
        self.actuator = actuator
        self.noise_std = check_scalar("noise_std", noise_std, low=0.0)
        self.servo_time_constant = check_scalar(
            "servo_time_constant", servo_time_constant, low=0.0, low_open=True
        )
        src, joints, site = _normalise_source(source, joint_names, site, gravity)
        self.source = src
        self.model, self.chain, self.servo = self._build(
            src, joints, site, gravity, gravity_compensation, kv, kp
        )
        self.gravity_compensation = bool(gravity_compensation)
        self.n = len(self.chain.joints)
        self.data = mj.MjData(self.model)
        self._q_cmd = np.zeros(self.n)
        self._stale = True
        self.reset(self.model.qpos0[self.chain.qpos])

    # ------------------------------------------------------------------ building
    def _build(
        self,
        src: MjcfSource,
        joints: Sequence[str] | None,
        site: str,
        gravity: bool,
        compensate: bool,
        kv: object,
        kp: object,
    ) -> tuple[mujoco.MjModel, Chain, Servo]:
        spec = src.spec()
        spec.option.timestep = self.dt / self.substeps
        if not gravity:
            spec.option.gravity = [0.0, 0.0, 0.0]
        if compensate:
            for body in spec.bodies:
                if body.name != spec.worldbody.name:
                    body.gravcomp = 1.0
        model = compile_spec(spec, src)
        chain = find_chain(model, joints, site)
        found = joint_actuators(model, chain)
        missing = [i for i, a in enumerate(found) if a is None]
        inertia = joint_inertia(model, chain.dof)
        kv_d, kp_d = design_gains(inertia, self.actuator, self.servo_time_constant)
        kv_arr = _gain("kv", kv, kv_d)
        kp_arr = _gain("kp", kp, kp_d) if self.actuator == "position" else kp_d
        for i in missing:
            _add_servo(spec, chain.joints[i], self.actuator, kv_arr[i], kp_arr[i])
        if missing:
            model = compile_spec(spec, src)
            chain = find_chain(model, chain.joints, site)
            found = joint_actuators(model, chain)
        return model, chain, self._servo(model, chain, found, missing, inertia)

    def _servo(
        self,
        model: mujoco.MjModel,
        chain: Chain,
        found: list[int | None],
        missing: list[int],
        inertia: np.ndarray,
    ) -> Servo:
        kvs, kps, ids = [], [], []
        for name, a in zip(chain.joints, found, strict=True):
            assert a is not None
            kind, kv, kp = _actuator_kind(model, a)
            if kind != self.actuator:
                raise InvalidInputError(
                    f"actuator {model.actuator(a).name!r} on joint {name!r} is "
                    f"{'not a velocity or position servo' if kind is None else 'a ' + kind}"
                    f" servo, but actuator={self.actuator!r} was requested; use a matching "
                    "plant actuator, or remove the joint's actuators to let qpik add servos"
                )
            kvs.append(kv)
            kps.append(kp)
            ids.append(a)
        kv_a, kp_a = np.array(kvs), np.array(kps)
        tau = inertia / kv_a if self.actuator == "velocity" else np.sqrt(inertia / kp_a)
        added = np.zeros(len(ids), bool)
        added[missing] = True
        ids_a = np.array(ids)
        return Servo(
            self.actuator, ids_a, kv_a, kp_a, model.actuator_gear[ids_a, 0].copy(), added, tau
        )

    # ---------------------------------------------------------------- the protocol
    @property
    def joint_names(self) -> tuple[str, ...]:
        """Controlled joints, in the order of ``q``."""
        return self.chain.joints

    def reset(self, q0: np.ndarray) -> None:
        """At rest at ``q0`` (n,) [rad]; joints not controlled at ``qpos0``."""
        q0 = check_vector("q0", q0, self.n)
        m, d = self.model, self.data
        self._mj.mj_resetData(m, d)
        d.qpos[self.chain.qpos] = q0
        self._q_cmd = q0.copy()
        hold = self.servo.gear * q0 if self.actuator == "position" else np.zeros(self.n)
        d.ctrl[self.servo.actuator] = hold
        self._mj.mj_forward(m, d)
        self._stale = False

    def step(self, v: np.ndarray) -> np.ndarray:
        """Apply ``v`` (n,) [rad/s] over ``dt`` (``substeps`` physics steps); return ``q``."""
        v = check_vector("v", v, self.n)
        advance(self._mj, self.model, self.data, self.servo, self._q_cmd, v, self.substeps)
        self._q_cmd = self._q_cmd + v * self.dt
        self._stale = True
        return self.q

    @property
    def q(self) -> np.ndarray:
        """Actual joint position (n,) [rad]."""
        return self.data.qpos[self.chain.qpos].copy()

    @property
    def q_cmd(self) -> np.ndarray:
        """Commanded joint position (n,) [rad], the integral of the commands."""
        return self._q_cmd.copy()

    @property
    def qvel(self) -> np.ndarray:
        """Measured joint velocity (n,) [rad/s]: MuJoCo's ``qvel`` at the sample."""
        return self.data.qvel[self.chain.dof].copy()

    @property
    def qacc(self) -> np.ndarray:
        """MuJoCo's ``qacc`` (n,) [rad/s²] of the last physics step (instantaneous)."""
        return self.data.qacc[self.chain.dof].copy()

    def ee_position(self) -> np.ndarray:
        """Actual position of the end-effector site (3,) [m]."""
        if self._stale:  # mj_step leaves the kinematics of the step's start
            self._mj.mj_kinematics(self.model, self.data)
            self._stale = False
        return self.data.site_xpos[self.chain.site].copy()

    def measure(self, rng: np.random.Generator | None) -> np.ndarray:
        """``x_site + N(0, σ² I)`` (3,) [m]; ``rng`` is required when ``σ > 0``."""
        x = self.ee_position()
        if self.noise_std == 0.0:
            return x
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError(
                f"measure needs an np.random.Generator when noise_std={self.noise_std} > 0, "
                f"got {type(rng).__name__}"
            )
        return x + rng.normal(0.0, self.noise_std, 3)

    # ------------------------------------------------------------- servo margins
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

    def describe(self) -> dict[str, Any]:
        """Facts for reports: servo kind, gains, time constants, physics step, compensation."""
        s = self.servo
        return {
            "actuator": s.kind,
            "substeps": self.substeps,
            "physics_step": self.model.opt.timestep,
            "gravity": self.model.opt.gravity.tolist(),
            "gravity_compensation": self.gravity_compensation,
            "servo_added": s.added.tolist(),
            "kv": s.kv.tolist(),
            "kp": s.kp.tolist(),
            "servo_time_constant_qpos0": s.time_constant.tolist(),
        }


def advance(
    mj: Any,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    servo: Servo,
    q_cmd: np.ndarray,
    v: np.ndarray,
    substeps: int,
) -> None:
    """``substeps`` physics steps under command ``v`` [rad/s] from commanded position ``q_cmd``
    [rad] (velocity servos: ``ctrl = g v``; position servos: the midpoint of the ramp)."""
    h = model.opt.timestep
    if servo.kind == "velocity":
        data.ctrl[servo.actuator] = servo.gear * v
        for _ in range(substeps):
            mj.mj_step(model, data)
        return
    for r in range(substeps):
        data.ctrl[servo.actuator] = servo.gear * (q_cmd + v * ((r + 0.5) * h))
        mj.mj_step(model, data)


def _gain(name: str, value: object, default: np.ndarray) -> np.ndarray:
    if value is None:
        return default
    if np.ndim(value) == 0:
        value = np.full(default.shape, check_scalar(name, value, low=0.0, low_open=True))
    arr = check_vector(name, value, default.shape[0])
    if np.any(arr <= 0.0):
        raise InvalidInputError(f"{name} must be > 0 for every joint, got {arr}")
    return arr


def _normalise_source(
    source: object, joints: Sequence[str] | None, site: str, gravity: bool
) -> tuple[MjcfSource, Sequence[str] | None, str]:
    """``(MjcfSource, joints, site)`` of any accepted source (class doc)."""
    if isinstance(source, (DHChain, MujocoRobot)) and (joints is not None or site != EE_SITE):
        raise InvalidInputError(
            f"joint_names and site name the joints of an MJCF file; a {type(source).__name__} "
            "brings its own"
        )
    if isinstance(source, DHChain):
        return MjcfSource.xml(to_mjcf(source, gravity=gravity)), joint_names(source), EE_SITE
    if isinstance(source, MujocoRobot):
        return source.source, source.joint_names, source.site
    if isinstance(source, MjcfSource):
        return source, joints, site
    if isinstance(source, (str, Path)):
        return MjcfSource.file(source), joints, site
    raise InvalidInputError(
        "source must be a DHChain, MujocoRobot, MjcfSource or MJCF path, got "
        f"{type(source).__name__}"
    )
