r"""The controlled joints of a MuJoCo model and their limits.

Chain
-----
The controlled joints are hinge joints named in the config, each on the path from the world to
the body of the end-effector site (else it could not move the site). MuJoCo orders joints
depth-first, and joints of one body act in order, so along that path the joints are totally
ordered: joint :math:`a` is an ancestor of joint :math:`b` when it comes first. Joints of the
model that are not named are held at the model's reference ``qpos0``.

Limits
------
Position limits come from the model's ``jnt_range`` (``±inf`` for a joint without a range);
MJCF has no velocity or acceleration limits, so ``v_max`` and ``a_max`` (and the optional
``j_max``) must be given; the config may also override ``q_min``/``q_max``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InvalidInputError
from .limits import JointLimits
from .mjcf_source import import_mujoco

if TYPE_CHECKING:  # pragma: no cover
    import mujoco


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
