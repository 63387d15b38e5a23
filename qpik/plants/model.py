r"""Robot kinematics from a MuJoCo model: a user's MJCF, or one generated from a DH chain.

:class:`MujocoRobot` gives the controller what :class:`~qpik.robots.DHChain` gives it (``n``,
``limits``, ``position``, ``jacobian``, ``hessian``, ``manipulability``,
``manipulability_gradient``, ``kinematics``), computed by MuJoCo on the model's own bodies.

Chain
-----
The controlled joints are hinge joints named in the config, each on the path from the world to
the body of the end-effector site (else it could not move the site). MuJoCo orders joints
depth-first, and joints of one body act in order, so along that path the joints are totally
ordered: joint :math:`a` is an ancestor of joint :math:`b` when it comes first. Joints of the
model that are not named are held at the model's reference ``qpos0``.

Kinematics
----------
With :math:`z_j` the world axis of joint ``j`` (``xaxis``), the position Jacobian comes from
``mj_jacSite`` (column :math:`J_j = z_j \times (p_e - p_j)`, :math:`p_j` = ``xanchor``). The
kinematic Hessian :math:`H_{ij} = \partial J_j / \partial q_i` of a serial hinge chain is

.. math::

    H_{ij} = z_{a} \times J_{b}, \qquad a = \text{the ancestor of } \{i, j\},\;
    b = \text{the other one},

because turning the ancestor joint rotates the descendant's axis and the site about
:math:`z_a` (so :math:`\partial J_b / \partial q_a = z_a \times J_b`), while turning the
descendant moves only the site (:math:`\partial J_a / \partial q_b = z_a \times J_b`). This is
:mod:`qpik.robots.chain`'s :math:`H_{ij} = z_{\min(i,j)} \times J_{\max(i,j)}` with "min"
meaning "ancestor", so the user may list the joints in any order. No finite differences: the
tests check :math:`H` against finite differences of ``mj_jacSite`` and
:math:`\sum_i H_i \dot q_i` against MuJoCo's own ``mj_jacDot``. The manipulability
:math:`w = \sqrt{\det(J J^T)}` and its gradient use the same function as the DH chains
(:func:`qpik.robots.manipulability_gradient_from`).

Limits
------
Position limits come from the model's ``jnt_range`` (``±inf`` for a joint without a range);
MJCF has no velocity or acceleration limits, so ``v_max`` and ``a_max`` (and the optional
``j_max``) must be given; the config may also override ``q_min``/``q_max``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import check_vector
from ..errors import ConfigError, InvalidInputError, QPIKError
from ..robots.chain import DHChain, cross, manipulability_gradient_from
from ..robots.limits import JointLimits
from ..robots.mjcf import EE_SITE, MissingDependencyError, joint_names, to_mjcf

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

#: prefix of an MJCF path that names a file shipped in ``qpik/data`` (``"qpik:example_arm.xml"``)
PACKAGE_PREFIX = "qpik:"
#: MuJoCo version that has ``MjSpec`` (model editing), needed by the MuJoCo plant
MIN_MUJOCO = "3.2"


def import_mujoco() -> ModuleType:
    """``import mujoco``, or :class:`~qpik.robots.mjcf.MissingDependencyError` with the fix."""
    try:
        import mujoco
    except ImportError as exc:
        raise MissingDependencyError(
            "mujoco is required for the MuJoCo robot and plant but is not installed; install "
            f"it with `pip install 'qpik[mujoco]'` (mujoco>={MIN_MUJOCO})"
        ) from exc
    if not hasattr(mujoco, "MjSpec"):
        raise MissingDependencyError(
            f"mujoco {getattr(mujoco, '__version__', '?')} is too old for qpik's MuJoCo plant "
            f"(needs MjSpec, mujoco>={MIN_MUJOCO}); upgrade with `pip install -U 'qpik[mujoco]'`"
        )
    return mujoco


@dataclass(frozen=True)
class MjcfSource:
    """Where a model comes from, so a plant can parse and edit its own copy.

    ``kind`` is ``"file"`` (``text`` is a path; includes and meshes resolve next to it) or
    ``"xml"`` (``text`` is the MJCF document).
    """

    kind: str
    text: str

    @classmethod
    def file(cls, path: str | Path) -> MjcfSource:
        """A file source; ``"qpik:NAME"`` names a file shipped in ``qpik/data``."""
        return cls("file", str(resolve_path(path)))

    @classmethod
    def xml(cls, xml: str) -> MjcfSource:
        """An MJCF document held in memory."""
        return cls("xml", str(xml))

    def spec(self) -> mujoco.MjSpec:
        """A fresh, editable ``mujoco.MjSpec`` of the model."""
        mj = import_mujoco()
        try:
            if self.kind == "file":
                return mj.MjSpec.from_file(self.text)
            return mj.MjSpec.from_string(self.text)
        except Exception as exc:  # MuJoCo raises ValueError with the parser's message
            where = self.text if self.kind == "file" else "the MJCF string"
            raise InvalidInputError(f"could not load MJCF from {where}: {exc}") from exc

    def compile(self) -> mujoco.MjModel:
        """The compiled model."""
        return compile_spec(self.spec(), self)

    @property
    def label(self) -> str:
        """File path or ``"<xml>"``, for messages."""
        return self.text if self.kind == "file" else "<xml>"


def compile_spec(spec: mujoco.MjSpec, source: MjcfSource) -> mujoco.MjModel:
    """``spec.compile()`` with MuJoCo's error re-raised as :class:`InvalidInputError`."""
    try:
        return spec.compile()
    except Exception as exc:
        raise InvalidInputError(f"could not compile MJCF {source.label}: {exc}") from exc


def resolve_path(path: str | Path) -> Path:
    """An existing MJCF path: absolute, relative to the working directory, or ``qpik:NAME``."""
    text = str(path)
    if text.startswith(PACKAGE_PREFIX):
        name = text[len(PACKAGE_PREFIX) :]
        found = Path(str(resources.files("qpik") / "data" / name))
        shipped = sorted(p.name for p in Path(str(resources.files("qpik") / "data")).glob("*.xml"))
        if not found.is_file():
            raise InvalidInputError(
                f"mjcf={text!r}: qpik ships no file {name!r}; shipped MJCF files: {shipped}"
            )
        return found
    p = Path(text).expanduser()
    if not p.is_file():
        raise InvalidInputError(
            f"mjcf={text!r}: no such file (resolved to {p.resolve()}; relative paths are taken "
            f"from the working directory, and 'qpik:NAME' names a file shipped with qpik)"
        )
    return p.resolve()


# ------------------------------------------------------------------------------ the chain
@dataclass(frozen=True)
class Chain:
    """Indices of the controlled joints in a compiled model (see :func:`find_chain`).

    ``joints`` the names (user order), ``jnt`` joint ids, ``qpos``/``dof`` their addresses,
    ``rank`` their depth along the path to the site (0 = nearest the world), ``site`` the site
    id and ``path`` every joint id from the world to the site body, in order.
    """

    joints: tuple[str, ...]
    jnt: np.ndarray
    qpos: np.ndarray
    dof: np.ndarray
    rank: np.ndarray
    site: int
    path: tuple[int, ...]


def _names(model: mujoco.MjModel, obj: str, count: int) -> list[str]:
    return [getattr(model, obj)(i).name for i in range(count)]


def path_joints(model: mujoco.MjModel, body: int) -> list[int]:
    """Joint ids from the world down to ``body``, in the order MuJoCo applies them."""
    bodies = []
    while body > 0:
        bodies.append(body)
        body = int(model.body_parentid[body])
    out: list[int] = []
    for b in reversed(bodies):
        adr, num = int(model.body_jntadr[b]), int(model.body_jntnum[b])
        out.extend(range(adr, adr + num))
    return out


def find_chain(model: mujoco.MjModel, joints: Sequence[str] | None, site: str) -> Chain:
    """Locate and validate the controlled joints and the site (errors name what is valid).

    ``joints=None`` takes every hinge joint on the path from the world to the site, in order.
    """
    mj = import_mujoco()
    sites = _names(model, "site", model.nsite)
    if site not in sites:
        raise InvalidInputError(f"site={site!r} is not a site of the model; its sites: {sites}")
    site_id = sites.index(site)
    path = path_joints(model, int(model.site_bodyid[site_id]))
    hinge = int(mj.mjtJoint.mjJNT_HINGE)
    if joints is None:
        joints = [model.joint(j).name for j in path if int(model.jnt_type[j]) == hinge]
        if not joints:
            raise InvalidInputError(f"no hinge joint moves site {site!r}")
    all_joints = _names(model, "joint", model.njnt)
    names = [str(j) for j in joints]
    if len(set(names)) != len(names) or not names:
        raise InvalidInputError(f"joints must be distinct and non-empty, got {names}")
    ids = []
    for name in names:
        if name not in all_joints:
            raise InvalidInputError(
                f"joint {name!r} is not a joint of the model; its joints: {all_joints}"
            )
        j = all_joints.index(name)
        if int(model.jnt_type[j]) != hinge:
            kind = mj.mjtJoint(int(model.jnt_type[j])).name
            raise InvalidInputError(
                f"joint {name!r} is a {kind} joint; qpik controls hinge joints only"
            )
        if j not in path:
            on_path = [model.joint(k).name for k in path]
            raise InvalidInputError(
                f"joint {name!r} does not move site {site!r} (it is not on the path from the "
                f"world to the site's body); joints on that path: {on_path}"
            )
        ids.append(j)
    jnt = np.array(ids)
    return Chain(
        tuple(names),
        jnt,
        model.jnt_qposadr[jnt].copy(),
        model.jnt_dofadr[jnt].copy(),
        np.array([path.index(j) for j in ids]),
        site_id,
        tuple(path),
    )


def model_limits(
    model: mujoco.MjModel, chain: Chain, overrides: Mapping[str, object]
) -> JointLimits:
    """Joint limits: ``q_min``/``q_max`` from ``jnt_range`` (``±inf`` without a range) unless
    overridden; ``v_max``, ``a_max`` (required) and ``j_max`` from ``overrides``."""
    missing = sorted({"v_max", "a_max"} - set(overrides))
    if missing:
        raise InvalidInputError(
            f"limits are missing {missing}: MJCF has no joint velocity or acceleration limits, "
            "give them in [robot.limits] (rad/s, rad/s²)"
        )
    unknown = sorted(set(overrides) - {"q_min", "q_max", "v_max", "a_max", "j_max"})
    if unknown:
        raise InvalidInputError(
            f"limits: unknown key(s) {unknown}; valid: ['a_max', 'j_max', 'q_max', 'q_min', "
            "'v_max']"
        )
    limited = model.jnt_limited[chain.jnt].astype(bool)
    rng = model.jnt_range[chain.jnt]
    q_min = np.where(limited, rng[:, 0], -math.inf)
    q_max = np.where(limited, rng[:, 1], math.inf)
    fields: dict[str, Any] = {"q_min": q_min, "q_max": q_max, **overrides}
    return JointLimits.create(len(chain.joints), **fields)


# ------------------------------------------------------------------------------ the robot
class MujocoRobot:
    """Kinematics of a serial hinge chain of a MuJoCo model, for the controllers (module doc).

    Parameters
    ----------
    source : MjcfSource
        The MJCF (file or string). Prefer :meth:`from_file`, :meth:`from_xml`,
        :meth:`from_chain`.
    joints : sequence of str, optional
        Names of the controlled hinge joints (``q`` follows this order). Default: every hinge
        joint between the world and the site.
    site : str
        End-effector site (default ``"ee"``).
    limits : JointLimits or mapping
        Complete limits, or a mapping with ``v_max`` [rad/s] and ``a_max`` [rad/s²] (scalars
        or per joint), optional ``j_max`` [rad/s³] and ``q_min``/``q_max`` [rad] overriding
        the model's ``jnt_range``.
    name : str, optional
        Label for reports (default: the model's name).

    Notes
    -----
    The robot compiles and owns its model and data; it never changes a caller's objects.
    """

    def __init__(
        self,
        source: MjcfSource,
        joints: Sequence[str] | None = None,
        site: str = EE_SITE,
        *,
        limits: JointLimits | Mapping[str, object],
        name: str | None = None,
    ) -> None:
        mj = import_mujoco()
        if not isinstance(source, MjcfSource):
            raise InvalidInputError(
                f"source must be an MjcfSource (use MujocoRobot.from_file / from_xml), got "
                f"{type(source).__name__}"
            )
        self._mj = mj
        self.source = source
        self.model = source.compile()
        self.chain = find_chain(self.model, joints, site)
        if isinstance(limits, JointLimits):
            if limits.n != self.n:
                raise InvalidInputError(f"limits are for {limits.n} joints, the chain has {self.n}")
            self.limits = limits
        else:
            self.limits = model_limits(self.model, self.chain, dict(limits))
        self.site = site
        self.name = str(name) if name is not None else (self.model.names.split(b"\0")[0].decode())
        self._data = mj.MjData(self.model)
        self._jacp = np.zeros((3, self.model.nv))
        rank = self.chain.rank
        first = rank[:, None] <= rank[None, :]  # joint i is joint j's ancestor (or i == j)
        i, j = np.indices((self.n, self.n))
        self._anc = np.where(first, i, j)  # H_ij = z[anc] x J[:, desc]
        self._desc = np.where(first, j, i)

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_file(
        cls,
        path: str | Path,
        joints: Sequence[str] | None = None,
        site: str = EE_SITE,
        *,
        limits: JointLimits | Mapping[str, object],
        name: str | None = None,
    ) -> MujocoRobot:
        """From an MJCF file (absolute, relative to the working directory, or ``qpik:NAME``)."""
        return cls(MjcfSource.file(path), joints, site, limits=limits, name=name)

    @classmethod
    def from_xml(
        cls,
        xml: str,
        joints: Sequence[str] | None = None,
        site: str = EE_SITE,
        *,
        limits: JointLimits | Mapping[str, object],
        name: str | None = None,
    ) -> MujocoRobot:
        """From an MJCF document in memory."""
        return cls(MjcfSource.xml(xml), joints, site, limits=limits, name=name)

    @classmethod
    def from_chain(cls, chain: DHChain) -> MujocoRobot:
        """The MuJoCo twin of a DH chain (:func:`qpik.robots.mjcf.to_mjcf`, no actuators)."""
        return cls.from_xml(
            to_mjcf(chain), joint_names(chain), EE_SITE, limits=chain.limits, name=chain.name
        )

    # ---------------------------------------------------------------------- basics
    @property
    def n(self) -> int:
        """Number of controlled joints."""
        return len(self.chain.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the controlled joints, in the order of ``q``."""
        return self.chain.joints

    def __repr__(self) -> str:
        return f"MujocoRobot(name={self.name!r}, n={self.n}, site={self.site!r})"

    def with_limits(self, limits: JointLimits) -> MujocoRobot:
        """A copy with other joint limits."""
        return MujocoRobot(self.source, self.joint_names, self.site, limits=limits, name=self.name)

    def check_q(self, q: object, name: str = "q") -> np.ndarray:
        """Validate a joint vector: shape ``(n,)``, finite."""
        return check_vector(name, q, self.n)

    # ------------------------------------------------------------------ kinematics
    def _forward(self, q: np.ndarray) -> None:
        d = self._data
        d.qpos[self.chain.qpos] = q
        self._mj.mj_kinematics(self.model, d)
        self._mj.mj_comPos(self.model, d)  # cdof, used by mj_jacSite

    def _jac(self, q: np.ndarray) -> np.ndarray:
        self._forward(q)
        self._mj.mj_jacSite(self.model, self._data, self._jacp, None, self.chain.site)
        return self._jacp[:, self.chain.dof].copy()

    def position(self, q: object) -> np.ndarray:
        """End-effector position ``x(q)`` (3,) [m] (site ``site`` in the world frame)."""
        self._forward(self.check_q(q))
        return self._data.site_xpos[self.chain.site].copy()

    def jacobian(self, q: object) -> np.ndarray:
        """Position Jacobian ``J(q)`` (3, n) [m/rad], from ``mj_jacSite``."""
        return self._jac(self.check_q(q))

    def position_and_jacobian(self, q: object) -> tuple[np.ndarray, np.ndarray]:
        """``(x(q), J(q))`` from one forward pass."""
        jac = self._jac(self.check_q(q))
        return self._data.site_xpos[self.chain.site].copy(), jac

    def pose(self, q: object) -> np.ndarray:
        """World pose of the site ``T(q)`` (4, 4): ``site_xmat`` and ``site_xpos`` [m]."""
        self._forward(self.check_q(q))
        t = np.eye(4)
        t[:3, :3] = self._data.site_xmat[self.chain.site].reshape(3, 3)
        t[:3, 3] = self._data.site_xpos[self.chain.site]
        return t

    def pose_jacobian(self, q: object) -> np.ndarray:
        """World Jacobian ``[J_v; J_ω]`` (6, n) of the site (LOCAL_WORLD_ALIGNED), from
        ``mj_jacSite``'s ``jacp`` [m/rad] and ``jacr`` [rad/rad]."""
        self._forward(self.check_q(q))
        jacp, jacr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        self._mj.mj_jacSite(self.model, self._data, jacp, jacr, self.chain.site)
        return np.vstack([jacp[:, self.chain.dof], jacr[:, self.chain.dof]])

    def axes(self, q: object) -> np.ndarray:
        """World axes ``z_j`` (n, 3) [1] of the controlled joints (MuJoCo's ``xaxis``)."""
        self._forward(self.check_q(q))
        return self._data.xaxis[self.chain.jnt].copy()

    def _hess(self, jac: np.ndarray) -> np.ndarray:
        z = self._data.xaxis[self.chain.jnt]
        # h[i, j] = z[anc(i, j)] x J[:, desc(i, j)]  -> (n, n, 3), then (n, 3, n)
        return cross(z[self._anc], jac.T[self._desc]).transpose(0, 2, 1)

    def hessian(self, q: object) -> np.ndarray:
        r"""Kinematic Hessian ``H`` (n, 3, n), ``H[i] = ∂J/∂q_i`` [m/rad²] (module doc):
        :math:`H[i][:, j] = z_a \times J_b`, ``a`` the ancestor of joints ``i, j``."""
        jac = self._jac(self.check_q(q))
        return self._hess(jac)

    def manipulability(self, q: object) -> float:
        """Yoshikawa manipulability ``w = sqrt(det(J Jᵀ))`` [m³]."""
        jac = self.jacobian(q)
        return float(np.sqrt(max(np.linalg.det(jac @ jac.T), 0.0)))

    def manipulability_gradient(self, q: object) -> np.ndarray:
        """Analytic ``∇w(q)`` (n,) [m³/rad] from the kinematic Hessian (finite at singularities)."""
        jac = self._jac(self.check_q(q))
        return manipulability_gradient_from(jac, self._hess(jac))

    def kinematics(self, q: object) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """``(x, J, w, ∇w)`` from one forward pass: what a controller step needs."""
        jac = self._jac(self.check_q(q))
        x = self._data.site_xpos[self.chain.site].copy()
        w = float(np.sqrt(max(np.linalg.det(jac @ jac.T), 0.0))) if self.n >= 3 else 0.0
        return x, jac, w, manipulability_gradient_from(jac, self._hess(jac))

    # ------------------------------------------------------------- scenario support
    @property
    def base(self) -> np.ndarray:
        """(4, 4) transform whose translation is the first joint's anchor [m] at ``qpos0``
        (the centre of the reach sphere; rotation identity)."""
        d = self._data
        d.qpos[:] = self.model.qpos0
        self._mj.mj_kinematics(self.model, d)
        t = np.eye(4)
        t[:3, 3] = d.xanchor[self.chain.path[0]]
        return t

    def reach(self) -> float:
        """Upper bound of ``‖x(q) − base‖`` [m]: the summed distances between consecutive joint
        anchors on the path to the site, then to the site (each is invariant under ``q``)."""
        d = self._data
        d.qpos[:] = self.model.qpos0
        self._mj.mj_kinematics(self.model, d)
        pts = [d.xanchor[j] for j in self.chain.path] + [d.site_xpos[self.chain.site]]
        return float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(pts)))


# ----------------------------------------------------------------------- config table
ROBOT_KEYS = ("mjcf", "joints", "site", "name", "limits")


def robot_from_table(spec: Mapping[str, object]) -> MujocoRobot:
    """A :class:`MujocoRobot` from a ``[robot]`` table with an ``mjcf`` key::

        [robot]
        mjcf = "qpik:example_arm.xml"   # or a path (absolute, or from the working directory)
        joints = ["shoulder_pan", ...]   # optional: default every hinge joint up to the site
        site = "ee"                      # optional
        [robot.limits]                   # v_max [rad/s], a_max [rad/s²] required; j_max,
        v_max = 1.0                      # q_min, q_max [rad] optional (default jnt_range)
        a_max = 10.0

    Raises
    ------
    ConfigError
        Naming the key and what is valid.
    """
    unknown = sorted(set(spec) - set(ROBOT_KEYS))
    if unknown:
        raise ConfigError(
            f"robot: unknown key(s) {unknown} with robot.mjcf; valid keys are {sorted(ROBOT_KEYS)}"
        )
    joints = spec.get("joints")
    if joints is not None and (
        not isinstance(joints, (list, tuple)) or not all(isinstance(j, str) for j in joints)
    ):
        raise ConfigError(f"robot.joints must be a list of joint names, got {joints!r}")
    site = spec.get("site", EE_SITE)
    if not isinstance(site, str):
        raise ConfigError(f"robot.site must be a site name, got {site!r}")
    limits = spec.get("limits", {})
    if not isinstance(limits, Mapping):
        raise ConfigError(f"robot.limits must be a table, got {type(limits).__name__}")
    name = spec.get("name")
    try:
        return MujocoRobot.from_file(
            str(spec["mjcf"]),
            joints,
            site,
            limits=limits,
            name=None if name is None else str(name),
        )
    except MissingDependencyError:
        raise
    except (QPIKError, TypeError, ValueError) as exc:
        raise ConfigError(f"robot: {exc}") from exc
