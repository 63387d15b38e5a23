r"""Robot kinematics from a MuJoCo model: a user's MJCF, or one generated from a DH chain.

:class:`MujocoRobot` gives the controller what :class:`~qpik.robots.DHChain` gives it (``n``,
``limits``, ``position``, ``jacobian``, ``hessian``, ``manipulability``,
``manipulability_gradient``, ``kinematics``), computed by MuJoCo on the model's own bodies.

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
:math:`w = \sqrt{\det(J J^T)}` and its gradient use the numpy trace/SVD form of the DH chains'
module docstring (:func:`qpik.robots.manipulability_gradient_from`), which takes this Hessian
in any joint order.

The chain and its limits: :mod:`qpik.robots.mujoco_chain`; the model source:
:mod:`qpik.robots.mjcf_source`.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .._validation import check_vector
from ..errors import ConfigError, InvalidInputError, QPIKError
from .chain import DHChain, cross, manipulability_gradient_from
from .frames import LinkFrames
from .limits import JointLimits
from .mjcf import EE_SITE, MissingDependencyError, joint_names, to_mjcf
from .mjcf_source import MjcfSource, import_mujoco
from .mujoco_chain import find_chain, model_limits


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

    def link_frames(self, q: object) -> np.ndarray:
        """World transforms along the chain at ``q`` (n + 2, 4, 4) [m]: the body the first
        controlled joint's body hangs from, each controlled joint (from the world to the site:
        the origin at its anchor ``xanchor``, the axes of its body ``xmat``), and the site
        (= :meth:`pose`)."""
        self._forward(self.check_q(q))
        d, model = self._data, self.model
        order = self.chain.jnt[np.argsort(self.chain.rank)]
        out = np.tile(np.eye(4), (self.n + 2, 1, 1))
        parent = int(model.body_parentid[int(model.jnt_bodyid[order[0]])])
        out[0, :3, :3], out[0, :3, 3] = d.xmat[parent].reshape(3, 3), d.xpos[parent]
        for i, j in enumerate(order):
            out[i + 1, :3, :3] = d.xmat[int(model.jnt_bodyid[j])].reshape(3, 3)
            out[i + 1, :3, 3] = d.xanchor[j]
        out[-1] = self.pose(q)
        return out

    def body_frames(self, q: object) -> LinkFrames:
        """The bodies of :mod:`qpik.robots.frames` at ``q`` (for collision geometry,
        :func:`qpik.collision.mjcf.mjcf_geometry`): body 0 the body the first joint's body
        hangs from, body ``i`` the MuJoCo body of controlled joint ``i`` (``xpos``, ``xmat``),
        the joints' world axes ``xaxis`` and anchors ``xanchor``. Needs the joints listed from
        the world to the site (``joints=None`` lists them so)."""
        order = np.argsort(self.chain.rank)
        if not np.array_equal(order, np.arange(self.n)):
            raise InvalidInputError(
                f"body_frames needs the joints in chain order (world to site): "
                f"{[self.chain.joints[i] for i in order]}, got {list(self.chain.joints)}"
            )
        self._forward(self.check_q(q))
        d, model = self._data, self.model
        poses = np.tile(np.eye(4), (self.n + 1, 1, 1))
        bodies = [int(model.body_parentid[int(model.jnt_bodyid[self.chain.jnt[0]])])]
        bodies += [int(model.jnt_bodyid[j]) for j in self.chain.jnt]
        for i, b in enumerate(bodies):
            poses[i, :3, :3], poses[i, :3, 3] = d.xmat[b].reshape(3, 3), d.xpos[b]
        axes, points = d.xaxis[self.chain.jnt].copy(), d.xanchor[self.chain.jnt].copy()
        return LinkFrames(poses, axes, points, np.zeros(self.n, dtype=bool))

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
