r"""The MuJoCo plant: qpik's joint-velocity commands drive a rigid-body arm through servos.

:class:`MujocoPlant` implements the :class:`~qpik.sim.plant.Plant` protocol of the kinematic
plant, so every method and experiment runs on either (``[plant] kind = "mujoco"``).

Model
-----
The arm is a DH chain turned into MJCF by :func:`qpik.robots.mjcf.to_mjcf` (capsule links of
aluminium, masses and inertias from the geometry), a :class:`~qpik.robots.mujoco.MujocoRobot`, or a
user's MJCF file. The plant parses its own copy (``MjSpec``) and sets the physics step
``h = dt / substeps`` on it; the caller's objects are never changed.

Servos
------
Each controlled joint has one velocity or position servo (:mod:`qpik.sim.plants.servo`: the
model's own, or one qpik adds with gains designed from the joint inertias).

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

Measured motion and its margin over the bounds: :mod:`qpik.sim.plants.margins`. Numerical
stability (the integrator, a divergence check after every step): :mod:`qpik.sim.plants.stability`.

Sensor: :math:`x_{meas} = x_{site} + \mathcal N(0, \sigma^2 I_3)` from the caller's
``np.random.Generator``, as on the kinematic plant.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..._validation import check_scalar, check_vector
from ...errors import InvalidInputError
from ...robots.chain import DHChain
from ...robots.mjcf import EE_SITE, joint_names, to_mjcf
from ...robots.mjcf_source import MjcfSource, compile_spec, import_mujoco
from ...robots.mujoco import MujocoRobot
from ...robots.mujoco_chain import Chain, find_chain
from .margins import ServoMargins
from .servo import (
    ACTUATORS,
    Servo,
    actuator_kind,
    add_servo,
    advance,
    check_gains,
    design_gains,
    joint_actuators,
    joint_inertia,
)
from .stability import (
    DivergenceGuard,
    captured_warnings,
    choose_integrator,
    design_time_constant,
)

if TYPE_CHECKING:  # pragma: no cover
    import mujoco


class MujocoPlant(ServoMargins):
    """A MuJoCo-simulated arm under joint-velocity commands (see the module doc).

    Parameters
    ----------
    source : DHChain, MujocoRobot, MjcfSource, str or Path
        The arm: a DH chain (MJCF from :func:`~qpik.robots.mjcf.to_mjcf`), a
        :class:`~qpik.robots.mujoco.MujocoRobot` (its model, joints and site), or an MJCF file.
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
        ``T`` [s], ``> 0``, of the servos qpik adds (:mod:`qpik.sim.plants.servo`).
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
        self._guard = DivergenceGuard(mj, self.model, self.chain)
        self._time = 0.0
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
        kv: ArrayLike | None,
        kp: ArrayLike | None,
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
        T = design_time_constant(self.servo_time_constant, float(model.opt.timestep))
        kv_d, kp_d = design_gains(inertia, self.actuator, T)
        kv_arr = check_gains("kv", kv, kv_d)
        kp_arr = check_gains("kp", kp, kp_d) if self.actuator == "position" else kp_d
        for i in missing:
            add_servo(spec, chain.joints[i], self.actuator, kv_arr[i], kp_arr[i])
        if missing:
            model = compile_spec(spec, src)
            chain = find_chain(model, chain.joints, site)
            found = joint_actuators(model, chain)
        servo = self._servo(model, chain, found, missing, inertia)
        model.opt.integrator, self.integrator_note = choose_integrator(
            model, servo, inertia, chain.joints
        )
        return model, chain, servo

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
            kind, kv, kp = actuator_kind(model, a)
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
    def time_constants(self) -> np.ndarray:
        """The servos' time constants (n,) [s] at ``qpos0``, per controlled joint: ``M_jj/k_v``
        (velocity servo) or ``sqrt(M_jj/k_p)`` (position servo), the first-order lag ``T_d``
        a controller's actuator model can take (:class:`~qpik.sim.plants.servo.Servo`)."""
        return self.servo.time_constant.copy()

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
        self._time = 0.0
        self._stale = False

    def step(self, v: np.ndarray) -> np.ndarray:
        """Apply ``v`` (n,) [rad/s] over ``dt`` (``substeps`` physics steps); return ``q``.

        Raises
        ------
        SimulationDivergedError
            The state became non-finite or huge (:mod:`qpik.sim.plants.stability`).
        """
        v = check_vector("v", v, self.n)
        guard = self._guard
        before = guard.counts(self.data)
        with captured_warnings(self._mj, guard.messages):
            advance(self._mj, self.model, self.data, self.servo, self._q_cmd, v, self.substeps)
        guard.check(self.data, before, self._time, self.dt)
        self._time += self.dt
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

    def describe(self) -> dict[str, Any]:
        """Facts for reports: servo kind, gains, time constants, physics step, compensation."""
        s = self.servo
        return {
            "actuator": s.kind,
            "substeps": self.substeps,
            "physics_step": self.model.opt.timestep,
            "integrator": self._mj.mjtIntegrator(int(self.model.opt.integrator)).name,
            "integrator_note": self.integrator_note,
            "gravity": self.model.opt.gravity.tolist(),
            "gravity_compensation": self.gravity_compensation,
            "servo_added": s.added.tolist(),
            "kv": s.kv.tolist(),
            "kp": s.kp.tolist(),
            "servo_time_constant_qpos0": s.time_constant.tolist(),
        }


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
