r"""The servos of the MuJoCo plant: one per controlled joint, kept from the model or added.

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
  first-order lag :math:`T \dot q + q = q_{cmd}` (docs/design.md §7) on the heaviest joint, a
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..._validation import check_scalar, check_vector
from ...errors import InvalidInputError
from ...robots.mjcf_source import import_mujoco

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

    from ...robots.mujoco_chain import Chain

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


def actuator_kind(model: mujoco.MjModel, a: int) -> tuple[str | None, float, float]:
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


def add_servo(spec: mujoco.MjSpec, joint: str, kind: str, kv: float, kp: float) -> None:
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


def check_gains(name: str, value: ArrayLike | None, default: np.ndarray) -> np.ndarray:
    """Servo gains (n,) > 0 from a scalar or per-joint ``value``; ``None`` gives ``default``."""
    if value is None:
        return default
    if np.ndim(value) == 0:
        value = np.full(default.shape, check_scalar(name, value, low=0.0, low_open=True))
    arr = check_vector(name, value, default.shape[0])
    if np.any(arr <= 0.0):
        raise InvalidInputError(f"{name} must be > 0 for every joint, got {arr}")
    return arr
