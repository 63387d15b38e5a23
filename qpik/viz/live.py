"""A live 3-D view of an arm in the browser, driven from the user's own loop (viser).

:func:`live` starts a `viser <https://viser.studio>`_ server (the ``qpik[viz]`` extra) and
returns a :class:`LiveView`; open its :attr:`~LiveView.url` in a browser, and call
:meth:`LiveView.update` with each new joint vector::

    view = qpik.viz.live(robot)          # view.url is the page
    for _ in range(steps):
        ...                              # your control cycle
        view.update(q, target=x_target)  # q (n,) [rad], target (3,) [m]

The arm is drawn as its links (straight segments between the origins of
:meth:`link_frames <qpik.robots.DHChain.link_frames>`: DH chains, URDF chains and MuJoCo
robots), a sphere at each joint, a small frame at the tip and, when given, the target as a red
sphere. Sizes follow the arm's reach, so a 0.1 m arm and a 1 m arm both fill the view.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from .._optional import require
from .._validation import check_vector
from ..errors import InvalidInputError
from .animate import arm_points

ARM_RGB = (31, 119, 180)  # links [0-255]
JOINT_RGB = (40, 40, 40)  # joint spheres [0-255]
TARGET_RGB = (214, 39, 40)  # target sphere [0-255]


def _wxyz(rotation: np.ndarray) -> np.ndarray:
    """Quaternion ``(w, x, y, z)`` of a (3, 3) rotation."""
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return np.array([w, x, y, z])


def _segments(points: np.ndarray) -> np.ndarray:
    """Consecutive points (k, 3) as line segments (max(k − 1, 1), 2, 3) [m] (a lone tip: a
    segment of zero length)."""
    if len(points) < 2:
        return np.stack([points[:1], points[:1]], axis=1)
    return np.stack([points[:-1], points[1:]], axis=1)


class LiveView:
    """A robot drawn in a viser scene, redrawn by :meth:`update` (module doc).

    Parameters
    ----------
    robot : Robot
        A robot with ``link_frames(q)`` (DH, URDF or MuJoCo), or any robot (its tip only).
    q : (n,) array, optional
        First configuration drawn [rad] (default zeros, clipped into the joint range).
    host : str
        Address the server listens on (``"127.0.0.1"``: this machine only).
    port : int
        TCP port of the page (1024-65535); when it is busy, viser takes the next free one
        (:attr:`url` has the port in use).
    """

    def __init__(
        self, robot: Any, *, q: object | None = None, host: str = "127.0.0.1", port: int = 8080
    ) -> None:
        if not isinstance(port, int) or not 1024 <= port <= 65535:
            raise InvalidInputError(f"port={port!r} must be an integer in [1024, 65535]")
        viser = require("viser", "viz", "qpik.viz.live")
        lim = robot.limits
        q0 = np.clip(np.zeros(robot.n), lim.q_min, lim.q_max) if q is None else q
        self.robot = robot
        q0 = robot.check_q(q0)
        pts = arm_points(robot, q0)
        # the links' summed lengths: the arm's reach (rigid links between revolute joints);
        # 1 m for a robot drawn by its tip only
        reach = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) > 1 else 1.0
        self.size = max(reach, 1e-3)  # [m]
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        centre = robot.base[:3, 3] if hasattr(robot, "base") else np.zeros(3)
        camera = self.server.initial_camera
        camera.look_at = tuple(centre + np.array([0.0, 0.0, 0.45 * self.size]))
        camera.position = tuple(centre + self.size * np.array([1.4, -1.4, 1.05]))
        camera.up = (0.0, 0.0, 1.0)
        self.server.scene.set_up_direction("+z")
        self.server.gui.main_panel.minimize()  # the page shows the scene, not the controls
        self.server.scene.add_grid(
            "/ground", 2.0 * self.size, 2.0 * self.size, cell_size=0.1 * self.size,
            section_size=0.5 * self.size, position=tuple(centre),
        )  # fmt: skip
        scene, size = self.server.scene, self.size
        self._links = scene.add_line_segments(
            "/arm_links", _segments(pts), ARM_RGB, thickness=0.025 * size
        )
        self._joints = [
            scene.add_icosphere(f"/arm_joint{i}", 0.03 * size, JOINT_RGB, position=tuple(p))
            for i, p in enumerate(pts)
        ]
        self._tip = scene.add_frame("/arm_tip", axes_length=0.12 * size, axes_radius=0.008 * size)
        self._target: Any = None
        self.update(q0)

    @property
    def url(self) -> str:
        """The page to open in a browser."""
        host = self.server.get_host()
        host = "localhost" if host in ("0.0.0.0", "127.0.0.1") else host
        return f"http://{host}:{self.server.get_port()}"

    def update(self, q: object, target: object | None = None) -> None:
        """Redraw the arm at ``q`` (n,) [rad], and the target (3,) [m] or (4, 4) pose if
        given (it stays where it was when omitted)."""
        q = self.robot.check_q(q)
        if target is not None:
            t = np.asarray(target, dtype=float)
            t = check_vector("target", t[:3, 3] if t.shape == (4, 4) else t, 3)
        pts = arm_points(self.robot, q)
        tip = self.robot.pose(q)
        with self.server.atomic():
            self._links.points = _segments(pts)
            for joint, p in zip(self._joints, pts, strict=True):
                joint.position = tuple(p)
            self._tip.wxyz, self._tip.position = _wxyz(tip[:3, :3]), tuple(tip[:3, 3])
            if target is not None:
                if self._target is None:
                    self._target = self.server.scene.add_icosphere(
                        "/target", 0.035 * self.size, TARGET_RGB
                    )
                self._target.position = tuple(t)

    def close(self) -> None:
        """Stop the server (the page goes blank)."""
        self.server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def live(
    robot: Any, *, q: object | None = None, host: str = "127.0.0.1", port: int = 8080
) -> LiveView:
    """Start a live view of ``robot`` (:class:`LiveView`; open ``view.url`` in a browser).

    Raises
    ------
    MissingDependencyError
        Without viser (``pip install 'qpik[viz]'``).
    InvalidInputError
        A port out of range, or a ``q`` of the wrong shape.
    """
    return LiveView(robot, q=q, host=host, port=port)
