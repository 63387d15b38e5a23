r"""World poses of a chain's link frames and the Jacobian of a point fixed on one of them.

A chain of ``n`` joints has ``n + 1`` rigid **bodies**: body 0 does not move (the base), and
body ``i`` (``1 ≤ i ≤ n``) moves with joints ``1 .. i``. Their frames:

* :class:`~qpik.robots.DHChain`: body ``i`` is DH frame ``i``, ``base · T_1 ⋯ T_i`` (body 0 the
  ``base`` transform); the ``tool`` transform is not a body (it is fixed on body ``n``);
* :class:`~qpik.robots.TreeChain` (a URDF chain): body ``i`` is the frame of the child link of
  moving joint ``i``, :math:`M_0 X_1(q_1) M_1 \cdots M_{i-1} X_i(q_i)`, and body 0 the world
  (the ``base`` link's frame). A link joined to its parent by a fixed joint lies on its parent's
  body at a fixed offset (:mod:`qpik.collision.urdf`).

The linear velocity of a point ``p`` (world coordinates) fixed on body ``b`` is
``ṗ = J_p v`` with the columns

.. math::

    J_{p,j} = z_j \times (p - o_j)\ \text{(revolute)}, \qquad z_j\ \text{(prismatic)}, \qquad
    0\ (j \ge b),

``z_j`` the world axis of joint ``j`` (0-based) and ``o_j`` a point on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InvalidInputError


@dataclass(frozen=True)
class LinkFrames:
    """The bodies of a chain at one ``q``.

    Attributes
    ----------
    poses : (n + 1, 4, 4) array
        World pose of each body's frame [m].
    axes : (n, 3) array
        World unit axis of each joint.
    points : (n, 3) array
        A world point on each joint's axis [m].
    prismatic : (n,) bool array
    """

    poses: np.ndarray
    axes: np.ndarray
    points: np.ndarray
    prismatic: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.axes.shape[0]

    def point_jacobian(self, body: int, point: np.ndarray) -> np.ndarray:
        """``J_p`` (3, n) [m/rad] of the world point ``point`` (3,) fixed on ``body`` (module
        doc)."""
        out = np.zeros((3, self.n))
        if body <= 0:
            return out
        z = self.axes[:body]
        arm = point[None, :] - self.points[:body]
        cols = np.cross(z, arm)
        pris = self.prismatic[:body]
        cols[pris] = z[pris]
        out[:, :body] = cols.T
        return out


def check_body(robot_n: int, body: object) -> int:
    """``body`` as an int in ``[0, n]``, or an :class:`~qpik.errors.InvalidInputError`."""
    if isinstance(body, bool) or not isinstance(body, (int, np.integer)):
        raise InvalidInputError(f"body must be an int in [0, {robot_n}], got {body!r}")
    if not 0 <= int(body) <= robot_n:
        raise InvalidInputError(f"body must be in [0, {robot_n}] (0 the base), got {body}")
    return int(body)


def dh_frames(links: np.ndarray, base: np.ndarray, modified: bool) -> LinkFrames:
    """Frames of a DH chain from its link transforms ``links`` (n, 4, 4) and ``base``."""
    n = links.shape[0]
    poses = np.empty((n + 1, 4, 4))
    poses[0] = base
    for i in range(n):
        poses[i + 1] = poses[i] @ links[i]
    # standard: joint i turns about z of frame i (= body i); modified: about z of frame i + 1
    carrier = poses[1:] if modified else poses[:-1]
    return LinkFrames(
        poses, carrier[:, :3, 2].copy(), carrier[:, :3, 3].copy(), np.zeros(n, dtype=bool)
    )


class FramesMixin:
    """``link_poses`` and ``point_jacobian`` for a chain that defines ``body_frames(q)``."""

    if TYPE_CHECKING:  # the chain's (a read-only property)

        @property
        def n(self) -> int: ...

    def body_frames(self, q: object) -> LinkFrames:  # pragma: no cover - overridden
        raise NotImplementedError

    def link_poses(self, q: object) -> np.ndarray:
        """World poses (n + 1, 4, 4) of the bodies 0 (base) .. n (:mod:`qpik.robots.frames`)."""
        return self.body_frames(q).poses

    def point_jacobian(self, q: object, body: int, point: object) -> np.ndarray:
        """Linear Jacobian (3, n) [m/rad] of the world point ``point`` (3,) [m] fixed on
        ``body`` (0 the base .. n) at ``q`` (:mod:`qpik.robots.frames`)."""
        from .._validation import check_vector

        body = check_body(self.n, body)
        p = check_vector("point", point, 3)
        return self.body_frames(q).point_jacobian(body, p)
