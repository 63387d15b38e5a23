r"""MuJoCo models (MJCF) generated from a DH chain, for cross-checks and physics simulation.

Construction
------------
Both DH conventions are written as one product of fixed transforms and joint rotations,

.. math::

    T(q) = M_0\, R_z(q_1)\, M_1\, R_z(q_2) \cdots R_z(q_n)\, M_n ,

where, with :math:`L_i(\theta)` the chain's link transform (``DHChain.link_transform``) at
:math:`\theta = \text{offset}_i`:

* standard: :math:`L_i = R_z(\theta_i) T_z(d_i) T_x(a_i) R_x(\alpha_i)` and
  :math:`R_z(q_i + o_i) = R_z(q_i) R_z(o_i)`, so :math:`M_0 = \text{base}`,
  :math:`M_i = L_i(o_i)` and :math:`M_n = L_n(o_n)\,\text{tool}`; body ``i`` sits on frame
  ``i-1``, whose :math:`z` axis is joint ``i``;
* modified: :math:`L_i = R_x(\alpha_{i-1}) T_x(a_{i-1}) R_z(\theta_i) T_z(d_i)` and
  :math:`R_z` commutes with :math:`T_z`, so :math:`L_i(q_i + o_i) = L_i(o_i) R_z(q_i)`,
  :math:`M_0 = \text{base}\,L_1(o_1)`, :math:`M_i = L_{i+1}(o_{i+1})` and
  :math:`M_n = \text{tool}`; body ``i`` sits on frame ``i``.

Each MuJoCo body ``link<i>`` is placed at :math:`M_{i-1}` relative to its parent and carries a
hinge ``joint<i>`` about its local :math:`z` through its origin, so ``qpos = q`` exactly (the
fixed offsets live in the body poses: ``q = 0`` means :math:`\theta = \text{offset}`). The end
effector is the site ``ee`` at :math:`M_n` in the last body. Floats are written with 17
significant digits, so MuJoCo's forward kinematics agrees with :class:`DHChain` to rounding
(about 1e-15 m).

Mass model
----------
Every body carries one capsule from its origin to the next body's origin (or to ``ee``), of
radius ``link_radius`` and uniform ``density``; a link of zero length gets a sphere instead, so
every body has positive mass and a positive-definite inertia. MuJoCo computes mass and inertia
from these geoms. Geoms do not collide (``contype = conaffinity = 0``): the model is for
kinematics and joint-space dynamics, not contact.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_scalar, check_vector
from ..errors import InvalidInputError, MissingDependencyError
from .chain import DHChain

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

ACTUATORS = ("velocity", "position")
EE_SITE = "ee"
ALUMINIUM_DENSITY = 2700.0  # [kg/m³]
SERVO_TIME_CONSTANT = 0.005  # [s], time constant of the default servo gains
GRAVITY_SAG = 0.01  # [rad/s], bound on the default velocity servo's steady error under gravity
_RADIUS_PER_REACH = 0.03  # default link radius as a fraction of the summed link lengths [-]
_FALLBACK_RADIUS = 0.01  # [m], when every link has zero length
_GRAVITY = 9.81  # [m/s²], along -z of the world (= the chain's base-expression frame)


def _import_mujoco() -> ModuleType:
    try:
        import mujoco
    except ImportError as exc:
        raise MissingDependencyError(
            "mujoco is required for MuJoCo models but is not installed; install the extra with "
            "`pip install 'qpik[mujoco]'`"
        ) from exc
    return mujoco


# ------------------------------------------------------------------------------ geometry
def fixed_transforms(chain: DHChain) -> list[np.ndarray]:
    r"""The fixed transforms :math:`M_0, \dots, M_n` of :math:`T(q) = M_0 \prod_i R_z(q_i) M_i`.

    Parameters
    ----------
    chain : DHChain
        A standard or modified DH chain with ``n`` joints.

    Returns
    -------
    list of (4, 4) arrays
        ``n + 1`` homogeneous transforms (translations in metres); see the module docstring.
    """
    n = chain.n
    links = [chain.link_transform(i, chain.rows[i].offset) for i in range(n)]
    if chain.convention == "standard":
        return [chain.base.copy(), *links[:-1], links[-1] @ chain.tool]
    return [chain.base @ links[0], *links[1:], chain.tool.copy()]


def _quat_wxyz(r: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` of a rotation matrix (MuJoCo's order; scipy's is
    ``(x, y, z, w)``)."""
    from scipy.spatial.transform import Rotation

    return np.roll(Rotation.from_matrix(r).as_quat(), 1)


def _fmt(values: Sequence[float] | np.ndarray) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.atleast_1d(values))


def _pose_attrs(t: np.ndarray) -> dict[str, str]:
    return {"pos": _fmt(t[:3, 3]), "quat": _fmt(_quat_wxyz(t[:3, :3]))}


def _reach(chain: DHChain) -> float:
    """Sum of link lengths ``Σ(|a_i| + |d_i|) + |tool translation|`` [m]."""
    return float(sum(abs(r.a) + abs(r.d) for r in chain.rows) + np.linalg.norm(chain.tool[:3, 3]))


def _link_geom(name: str, end: np.ndarray, radius: float, density: float, tiny: float) -> dict:
    attrs = {"name": name, "size": _fmt([radius]), "density": _fmt([density])}
    if np.linalg.norm(end) <= tiny:
        return {**attrs, "type": "sphere"}
    return {**attrs, "type": "capsule", "fromto": _fmt([0.0, 0.0, 0.0, *end])}


def _capsule_mass(length: float, radius: float, density: float) -> float:
    """Mass of a capsule [kg]: cylinder ``π r² l`` plus a sphere ``4/3 π r³``, times density."""
    return density * math.pi * radius**2 * (length + 4.0 / 3.0 * radius)


def default_gains(chain: DHChain, link_radius: float, density: float) -> tuple[float, float]:
    r"""Default servo gains ``(kv, kp)`` scaled to the arm.

    With :math:`m` the total link mass [kg] and :math:`r` the summed link length [m] (both as
    built by :func:`to_mjcf`), :math:`I = m r^2 / 3` [kg m²] (a uniform rod about its end: the
    stretched arm about its first joint), :math:`\tau_g = m g r` [N m] (a bound on any gravity
    torque), :math:`T` = ``SERVO_TIME_CONSTANT`` [s] and :math:`\epsilon` = ``GRAVITY_SAG``
    [rad/s],

    .. math::

        k_v = \max\!\left(\frac{I}{T}, \frac{\tau_g}{\epsilon}\right)
        \quad [\mathrm{N\,m\,s/rad}], \qquad
        k_p = \frac{k_v}{4 T} \quad [\mathrm{N\,m/rad}],

    i.e. a velocity servo with time constant at most :math:`T` whose steady-state error under
    gravity is below :math:`\epsilon`, and a position servo that is critically damped or
    over-damped (:math:`k_v^2 \ge 4 k_p I`) with gravity error below :math:`4 T \epsilon`
    [rad].
    """
    reach = max(_reach(chain), link_radius)
    ends = fixed_transforms(chain)[1:]
    mass = sum(_capsule_mass(float(np.linalg.norm(t[:3, 3])), link_radius, density) for t in ends)
    kv = max(mass * reach**2 / 3.0 / SERVO_TIME_CONSTANT, mass * _GRAVITY * reach / GRAVITY_SAG)
    return kv, kv / (4.0 * SERVO_TIME_CONSTANT)


# ------------------------------------------------------------------------------ public API
def joint_names(chain: DHChain) -> tuple[str, ...]:
    """Names of the hinge joints written by :func:`to_mjcf`: ``("joint1", ..., "jointN")``."""
    return tuple(f"joint{i + 1}" for i in range(chain.n))


def _check_gain(name: str, value: ArrayLike, n: int) -> np.ndarray:
    """A gain as an ``(n,)`` array, finite and > 0; a scalar applies to every joint."""
    if np.ndim(value) == 0:
        value = [check_scalar(name, value)] * n
    arr = check_vector(name, value, n)
    if np.any(arr <= 0.0):
        raise InvalidInputError(f"{name} must be > 0 for every joint, got {arr}")
    return arr


def to_mjcf(
    chain: DHChain,
    *,
    actuator: str | None = None,
    kv: float | Sequence[float] | None = None,
    kp: float | Sequence[float] | None = None,
    link_radius: float | None = None,
    density: float = ALUMINIUM_DENSITY,
    timestep: float = 0.001,
    gravity: bool = True,
    name: str | None = None,
) -> str:
    r"""Write an MJCF model of a DH chain.

    One body per link, nested; hinge joints ``joint1..jointN`` on the DH joint axes with
    ``qpos = q``; joint ranges from ``chain.limits`` (omitted for a joint whose ``q_min`` or
    ``q_max`` is infinite, since MuJoCo has no one-sided range); an end-effector site ``ee`` at
    the tool frame. See the module docstring for the construction and the mass model.

    Parameters
    ----------
    chain : DHChain
        Standard or modified DH chain with ``n`` joints.
    actuator : {"velocity", "position"} or None
        ``"velocity"``: one ``<velocity kv>`` servo per joint (``ctrl`` = joint velocity
        [rad/s]); ``"position"``: one ``<position kp kv>`` servo per joint (``ctrl`` = joint
        position [rad]); ``None``: no actuators. Actuators are named ``actuator1..N`` and have
        no control or force range.
    kv : float or (n,) sequence, optional
        Velocity gain [N·m·s/rad], > 0 (the damping of a position servo). Default: scaled to
        the arm, see :func:`default_gains`.
    kp : float or (n,) sequence, optional
        Position gain [N·m/rad], > 0, for ``actuator="position"``. Default: see
        :func:`default_gains`.
    link_radius : float, optional
        Capsule radius [m], > 0. Default ``0.03`` times the summed link length
        ``Σ(|a_i| + |d_i|) + |tool|`` (0.01 m if that is zero).
    density : float
        Link density [kg/m³], > 0; default aluminium, 2700 kg/m³.
    timestep : float
        Simulation time step [s], > 0. The integrator is ``implicitfast`` (implicit in the
        actuators' velocity gains, so stiff servos on light links stay stable).
    gravity : bool
        ``True``: gravity ``(0, 0, -9.81) m/s²`` in the world (the frame the chain's ``base``
        is expressed in); ``False``: no gravity.
    name : str, optional
        Model name; default ``chain.name``.

    Returns
    -------
    str
        The MJCF document.

    Raises
    ------
    InvalidInputError
        For an unknown ``actuator`` or a non-positive or non-finite number.
    """
    if not isinstance(chain, DHChain):
        raise InvalidInputError(f"chain must be a DHChain, got {type(chain).__name__}")
    if actuator is not None and actuator not in ACTUATORS:
        raise InvalidInputError(f"actuator must be one of {ACTUATORS} or None, got {actuator!r}")
    density = check_scalar("density", density, low=0.0, low_open=True)
    timestep = check_scalar("timestep", timestep, low=0.0, low_open=True)
    if link_radius is None:
        reach = _reach(chain)
        link_radius = _RADIUS_PER_REACH * reach if reach > 0.0 else _FALLBACK_RADIUS
    radius = check_scalar("link_radius", link_radius, low=0.0, low_open=True)
    kv_def, kp_def = default_gains(chain, radius, density)
    kv_arr = _check_gain("kv", kv_def if kv is None else kv, chain.n)
    kp_arr = _check_gain("kp", kp_def if kp is None else kp, chain.n)

    root = ET.Element("mujoco", model=chain.name if name is None else str(name))
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    g = (0.0, 0.0, -_GRAVITY) if gravity else (0.0, 0.0, 0.0)
    ET.SubElement(
        root, "option", timestep=_fmt([timestep]), gravity=_fmt(g), integrator="implicitfast"
    )
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", contype="0", conaffinity="0")
    world = ET.SubElement(root, "worldbody")
    _build_bodies(chain, world, radius, density)
    if actuator is not None:
        _build_actuators(chain, root, actuator, kv_arr, kp_arr)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


def _build_bodies(chain: DHChain, world: ET.Element, radius: float, density: float) -> None:
    fixed = fixed_transforms(chain)
    tiny = 1e-12 * max(_reach(chain), 1.0)
    pedestal = fixed[0][:3, 3] - chain.base[:3, 3]
    if np.linalg.norm(pedestal) > tiny:  # visual only: world geoms add no mass to the arm
        start = chain.base[:3, 3]
        ET.SubElement(
            world,
            "geom",
            name="base",
            type="capsule",
            size=_fmt([radius]),
            fromto=_fmt([*start, *fixed[0][:3, 3]]),
        )
    parent = world
    names = joint_names(chain)
    for i in range(chain.n):
        body = ET.SubElement(parent, "body", {"name": f"link{i + 1}", **_pose_attrs(fixed[i])})
        joint = {"name": names[i], "type": "hinge", "axis": "0 0 1", "pos": "0 0 0"}
        lo, hi = float(chain.limits.q_min[i]), float(chain.limits.q_max[i])
        if math.isfinite(lo) and math.isfinite(hi):
            joint["range"] = _fmt([lo, hi])
        ET.SubElement(body, "joint", joint)
        geom = _link_geom(f"link{i + 1}_geom", fixed[i + 1][:3, 3], radius, density, tiny)
        ET.SubElement(body, "geom", geom)
        parent = body
    site = {"name": EE_SITE, "size": _fmt([0.2 * radius]), **_pose_attrs(fixed[-1])}
    ET.SubElement(parent, "site", site)


def _build_actuators(
    chain: DHChain, root: ET.Element, kind: str, kv: np.ndarray, kp: np.ndarray
) -> None:
    act = ET.SubElement(root, "actuator")
    for i, joint in enumerate(joint_names(chain)):
        attrs = {"name": f"actuator{i + 1}", "joint": joint, "kv": _fmt([kv[i]])}
        if kind == "position":
            attrs["kp"] = _fmt([kp[i]])
        ET.SubElement(act, kind, attrs)


def load_model(chain: DHChain, **kwargs: Any) -> mujoco.MjModel:
    """Compile :func:`to_mjcf` ``(chain, **kwargs)`` into a ``mujoco.MjModel``.

    Raises
    ------
    MissingDependencyError
        If ``mujoco`` (the ``qpik[mujoco]`` extra) is not installed.
    """
    mujoco = _import_mujoco()
    return mujoco.MjModel.from_xml_string(to_mjcf(chain, **kwargs))
