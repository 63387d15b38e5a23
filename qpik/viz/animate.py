"""An animated GIF of a run: the arm's links moving, from a :class:`~qpik.sim.log.SimLog`.

Each frame draws, in 3-D and in millimetres, the arm at the log's actual joint positions (the
origins of :meth:`link_frames <qpik.robots.DHChain.link_frames>` joined by straight links),
the straight line of the cold start (``x_home`` to ``x_start``), the trajectory the run
synchronises to (``x_target`` over the whole run), the path the tip has drawn so far and the
current target point. The frames are written by matplotlib's animation writer with pillow
(the ``qpik[plots]`` extra). Nothing opens a window (matplotlib's Agg canvas).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .._optional import require
from ..errors import InvalidInputError
from ..sim.log import Phase

#: colours of the drawing (matplotlib names)
ARM_COLOUR = "tab:blue"
LINE_COLOUR = "0.45"
TARGET_COLOUR = "tab:red"
TRACE_COLOUR = "tab:orange"
MM = 1e3  # [mm/m]


def frame_indices(n_samples: int, dt: float, fps: float, max_frames: int) -> np.ndarray:
    """Log samples drawn as frames: every ``1/(fps dt)``-th sample (real time at ``fps``
    frames/s), or ``max_frames`` samples evenly spread when that gives more; the last sample
    always included."""
    if n_samples < 1:
        raise InvalidInputError(f"the log must have at least one sample, got {n_samples}")
    stride = max(1, round(1.0 / (fps * dt)))
    k = np.arange(0, n_samples, stride)
    if k.size > max_frames:
        k = np.linspace(0, n_samples - 1, max_frames).round().astype(int)
    if k[-1] != n_samples - 1:
        k = np.append(k, n_samples - 1)
    return np.unique(k)


def check_gif_path(path: str | Path) -> Path:
    """``path`` as a :class:`~pathlib.Path` if it ends in ``.gif`` and its folder exists, else
    :class:`~qpik.errors.InvalidInputError` naming it."""
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise InvalidInputError(f"animation file must end in .gif, got {str(path)!r}")
    if not path.parent.is_dir():
        raise InvalidInputError(f"animation folder {str(path.parent)!r} does not exist")
    return path


def arm_points(robot: Any, q: np.ndarray) -> np.ndarray:
    """Points (k, 3) [m] a drawing of the arm joins at ``q`` (n,): the link frames' origins,
    or only the tip for a robot without ``link_frames``."""
    frames = getattr(robot, "link_frames", None)
    if frames is None:
        return np.asarray(robot.position(q), dtype=float)[None]
    return np.asarray(frames(q))[:, :3, 3]


def _limits(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (3,) and half width of a cube holding ``points`` (m, 3), with a 5 % margin."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    half = max(float(np.max(hi - lo)) / 2.0 * 1.05, 1e-3)
    return (lo + hi) / 2.0, half


def animate_log(
    log: Any,
    robot: Any,
    path: str | Path,
    *,
    fps: float = 20.0,
    max_frames: int = 80,
    size: tuple[float, float] = (6.0, 5.0),
    dpi: int = 80,
) -> Path:
    """Write an animated GIF of ``log`` (a :class:`~qpik.sim.log.SimLog` of ``robot``).

    Parameters
    ----------
    log : SimLog
        The run: ``q_act`` (N+1, n) [rad], ``x_act``, ``x_target`` (N+1, 3) [m], ``x_home``,
        ``x_start`` (3,) [m], ``t`` [s], ``phase``.
    robot : Robot
        The arm the log was run on (its ``link_frames`` draws the links).
    path : str or Path
        The ``.gif`` to write (its folder must exist).
    fps : float
        Frames per second of the GIF [1/s]; the frames are real time when they fit in
        ``max_frames``.
    max_frames : int
        Most frames written (``>= 2``).
    size : (float, float)
        Figure size [in]; the GIF is ``size * dpi`` pixels.
    dpi : int
        Pixels per inch.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InvalidInputError
        ``path`` not ending in ``.gif``, its folder missing, or ``fps``/``max_frames`` out
        of range.
    MissingDependencyError
        Without matplotlib or pillow (``pip install 'qpik[plots]'``).
    """
    path = check_gif_path(path)
    if not (math.isfinite(fps) and fps > 0.0):
        raise InvalidInputError(f"fps={fps!r} must be a finite number > 0 frames/s")
    if int(max_frames) < 2:
        raise InvalidInputError(f"max_frames={max_frames!r} must be >= 2")
    require("PIL", "plots", "an animated GIF")
    animation = require("matplotlib.animation", "plots", "an animated GIF")
    figure = require("matplotlib.figure", "plots", "an animated GIF")
    agg = require("matplotlib.backends.backend_agg", "plots", "an animated GIF")

    frames = frame_indices(log.q_act.shape[0], float(log.dt), fps, int(max_frames))
    arms = np.array([arm_points(robot, log.q_act[k]) for k in frames]) * MM  # (F, m, 3)
    target, trace = np.asarray(log.x_target) * MM, np.asarray(log.x_act) * MM
    line = np.array([log.x_home, log.x_start]) * MM
    centre, half = _limits(np.vstack([arms.reshape(-1, 3), target, trace, line]))

    fig = figure.Figure(figsize=size, dpi=dpi)
    agg.FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    for set_lim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        set_lim(c - half, c + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.plot(*line.T, "--", color=LINE_COLOUR, lw=2.5, label="straight line")
    ax.plot(*target.T, ":", color=TARGET_COLOUR, lw=2.0, label="trajectory")
    (arm,) = ax.plot([], [], [], "-o", color=ARM_COLOUR, lw=3, ms=4, label="arm")
    (tip,) = ax.plot([], [], [], "-", color=TRACE_COLOUR, lw=1.0, label="tip path")
    (goal,) = ax.plot([], [], [], "x", color=TARGET_COLOUR, ms=9, mew=2, label="target")
    ax.legend(loc="upper left", fontsize=7)
    title = ax.set_title("")

    def draw(i: int) -> tuple[Any, ...]:
        k = int(frames[i])
        arm.set_data_3d(*arms[i].T)
        tip.set_data_3d(*trace[: k + 1].T)
        goal.set_data_3d(*target[k : k + 1].T)
        phase = "cold start" if int(log.phase[k]) == Phase.COLD_START else "tracking"
        title.set_text(f"{log.method}: t = {float(log.t[k]):.2f} s ({phase})")
        return arm, tip, goal, title

    movie = animation.FuncAnimation(fig, draw, frames=len(frames), blit=False)
    movie.save(str(path), writer=animation.PillowWriter(fps=fps), dpi=dpi)
    return path
