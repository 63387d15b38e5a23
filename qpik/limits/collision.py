r"""Collision avoidance rows: one velocity-damper row per shape pair within ``d_influence``
(and per pair beyond it whose braking bound a command within the velocity limits could reach).

For a pair (robot shape ``a``, robot shape or obstacle ``b``) at signed distance ``d`` with unit
normal ``n`` from ``a`` to ``b`` and witness points ``p_a``, ``p_b``
(:func:`qpik.collision.distance.distance`), the distance changes at

.. math:: \dot d = n^T (J_b(p_b) - J_a(p_a))\, v + n^T \dot p_{\text{obs}}(p_b)

(``J_x(p)`` the Jacobian of the point ``p`` fixed on the body of ``x``; 0 for an obstacle; the
last term only for an obstacle, its velocity at the witness point). The row is the
**discrete-step damper** (``docs/design.md`` §13): over one step of ``dt`` the gap to the
margin, ``g = d − d_min``, may shrink by at most the fraction ``ξ = min(1, k dt)``,

.. math:: d + \dot d\, dt - d_{\min} \ge (1 - \xi)(d - d_{\min})
   \iff -n^T(J_b - J_a)\, v \le \frac{\xi}{dt}(d - d_{\min}) + n^T \dot p_{\text{obs}},

``k`` [1/s] the damper ``gain``: the gap decays at most like ``e^{−k t}``, whatever ``dt``, so the
margin is never crossed to first order. The approach speed is also capped by the exact sampled
braking of the joint box (``docs/design.md`` §5) in the gap, ``D⁻¹(g)`` at
``min(a_brake, ½ Σ_j |G_j| a_max,j)``: the speed from which that deceleration stops within
``g``, no more than half what the joint box can give the pair's distance. So the right-hand
side is ``min(ξ g/dt, D⁻¹(g)) + nᵀṗ_obs``, and a pair farther than ``d_influence`` still gives
its row when that bound is below ``Σ_j |G_j| v_max,j`` (a command inside the velocity limits
could break it): a fast approach is braked at ``a_brake`` from as far as it takes, instead of
at once when the pair enters ``d_influence``.

These rows are first order in the step and see each pair alone: the change of the row along a
fast motion (``Ġ v``, centripetal terms) and two pairs that need opposite joint accelerations
are not in them. Given the previous command ``v`` (:meth:`CollisionLimit.compute_with_velocity`,
which the controller calls), the limit also reads the **braking path**: the joint box's hardest
braking from ``v`` (every joint at ``a_max,j`` after the step and the jerk ramp), sampled at
``T/4 … T`` (``T = max_j |v_j|/a_max,j``), against the obstacles where they are (a moving
obstacle's approach is the first row's ``nᵀṗ_obs``). Each pair whose closest sample is within
``d_influence`` gives one more row: its distance there to first
order in the command stays ``≥ d_min``, divided by the sample's time (a speed, as the other
rows). Braking on along that path meets every pair at once, so a command that keeps these
rows leaves the next step a command that keeps them too, to first order and between the
samples (``docs/design.md`` §13). Inside the margin
(``g < 0``) the first row asks the pair to separate at ``k |g|``.

Pairs: given by name, or all robot shape pairs on bodies that are not adjacent (same body or
parent–child) and not in contact at the zero configuration or in at least 95 % of random ones
(:func:`self_pairs`, the rule of MoveIt's collision-matrix generator), plus every robot shape
that can move (not on the base) with every obstacle. The rows are *relaxable*: the controller
meets them with the smallest violation the joint box allows, never the box
(:mod:`qpik.limits.relax`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import check_scalar, check_vector
from ..collision.distance import Contact, distance
from ..collision.geometry import Placed, RobotGeometry
from ..collision.obstacles import Obstacle
from ..collision.pairs import named_pairs, obstacle_pairs, self_pairs
from ..collision.shapes import GeometryError, shape_arrays
from ..compiled import collision_kernels as kernels
from ..compiled import collision_step
from ..compiled.chain_arrays import DHArrays, TreeArrays
from ..compiled.jit import HAVE_NUMBA
from ..robots.chain import DHChain
from ..robots.tree import TreeChain
from .base import Limit, LimitRows

_F64 = np.dtype(np.float64)


@dataclass(frozen=True)
class PairState:
    """One pair at one ``q``: names, the :class:`~qpik.collision.distance.Contact`."""

    a: str
    b: str
    contact: Contact


class CollisionLimit(Limit):
    """Collision-avoidance rows (module doc).

    Parameters
    ----------
    geometry : RobotGeometry
        The robot's shapes.
    obstacles : sequence of Obstacle
        Environment obstacles (moved by the user between steps with ``Obstacle.move``).
    pairs : sequence of (name, name), or None
        Explicit pairs: a robot link name and a link or obstacle name (every shape of each).
        ``None``: :func:`self_pairs` (if ``self_collision``) and every shape–obstacle pair.
    d_min : float
        Minimum distance [m], ``≥ 0``.
    d_influence : float
        Distance [m] ``> d_min`` under which a pair gives a row.
    gain : float
        Damper gain ``k`` [1/s] ``> 0``: the gap to ``d_min`` shrinks at most like ``e^{−k t}``.
    a_brake : float
        Braking deceleration [m/s²] ``> 0`` of the approach the rows plan with: the approach
        speed never exceeds what stops within the gap at ``a_brake``, or at half the
        deceleration the joint box can give that pair, ``Σ_j |G_j| a_max,j / 2``, if smaller.
    brake_samples : int
        Samples of the braking path (module doc) at ``T/K, 2T/K, …, T`` for ``K`` samples,
        ``≥ 0`` (0: no braking-path rows). Each costs the limit one more evaluation of the
        frames and every pair per step.
    self_collision : bool
        With ``pairs=None``: include the robot's own pairs.
    rng : numpy.random.Generator, optional
        For :func:`self_pairs` (needed when it runs).
    compiled : bool, optional
        The rows of primitive pairs from the numba kernels (``True``), their plain Python run
        (``False``, the same source), or numpy (``None``, the default when numba is missing).
        On a DH or URDF (tree) chain the kernels run the whole limit in one call, the robot's
        frames included (:mod:`qpik.compiled.collision_step`).
    """

    relaxable = True

    def __init__(
        self,
        geometry: RobotGeometry,
        obstacles: Sequence[Obstacle] = (),
        *,
        pairs: Sequence[tuple[str, str]] | None = None,
        d_min: float = 0.01,
        d_influence: float = 0.1,
        gain: float = 20.0,
        a_brake: float = 2.0,
        brake_samples: int = kernels.BRAKE_SAMPLES,
        self_collision: bool = True,
        rng: np.random.Generator | None = None,
        compiled: bool | None = None,
    ) -> None:
        if not isinstance(geometry, RobotGeometry):
            raise GeometryError(
                f"CollisionLimit.geometry must be a RobotGeometry, got {type(geometry).__name__}"
            )
        self.geometry = geometry
        self.obstacles = tuple(obstacles)
        for i, ob in enumerate(self.obstacles):
            if not isinstance(ob, Obstacle):
                raise GeometryError(f"obstacles[{i}] must be an Obstacle, got {type(ob).__name__}")
        self.d_min = check_scalar("CollisionLimit.d_min", d_min, low=0.0)
        self.d_influence = check_scalar("CollisionLimit.d_influence", d_influence, low=0.0)
        if not self.d_influence > self.d_min:
            raise GeometryError(
                f"CollisionLimit.d_influence={d_influence!r} must be > d_min={d_min!r} [m]"
            )
        self.gain = check_scalar("CollisionLimit.gain", gain, low=0.0, low_open=True)
        if compiled is None:
            compiled = True if HAVE_NUMBA else None
        self.compiled: Any = None  # the kernels' namespace (compiled or plain)
        self._step_run: Any = None  # the fused step's namespace (compiled or plain)
        if compiled is not None:
            self.compiled = kernels.compiled_run() if compiled else kernels.plain_run()
            run = collision_step.compiled_run() if compiled else collision_step.plain_run()
            self._step_run = run
        self._packed: dict[str, Any] | None = None
        self._fused: collision_step.CompiledRows | None = None
        self._fused_off = False  # a pair the kernels do not handle: the placed path runs
        self.a_brake = check_scalar("CollisionLimit.a_brake", a_brake, low=0.0, low_open=True)
        if isinstance(brake_samples, bool) or not isinstance(brake_samples, (int, np.integer)):
            raise GeometryError(
                f"CollisionLimit.brake_samples must be an int >= 0, got {brake_samples!r}"
            )
        if not 0 <= brake_samples <= 64:
            raise GeometryError(
                f"CollisionLimit.brake_samples={brake_samples!r} must be in [0, 64]"
            )
        self.brake_samples = int(brake_samples)
        if pairs is None:
            if self_collision:
                if rng is None:
                    raise GeometryError(
                        "CollisionLimit(pairs=None, self_collision=True) needs rng (a "
                        "numpy.random.Generator) to find the always-colliding pairs"
                    )
                self.self_pairs = self_pairs(geometry, rng)
            else:
                self.self_pairs = []
            self.obstacle_pairs = obstacle_pairs(geometry, len(self.obstacles))
        else:
            self.self_pairs, self.obstacle_pairs = named_pairs(geometry, self.obstacles, pairs)

    @property
    def self_pairs(self) -> list[tuple[int, int]]:
        """The robot pairs ``(i, j)`` (collider indices); setting them resets the kernels'
        arrays."""
        return self._self_pairs

    @self_pairs.setter
    def self_pairs(self, pairs: Sequence[tuple[int, int]]) -> None:
        self._self_pairs = [(int(i), int(j)) for i, j in pairs]
        self._forget()

    @property
    def obstacle_pairs(self) -> list[tuple[int, int]]:
        """The (collider, obstacle) index pairs; setting them resets the kernels' arrays."""
        return self._obstacle_pairs

    @obstacle_pairs.setter
    def obstacle_pairs(self, pairs: Sequence[tuple[int, int]]) -> None:
        self._obstacle_pairs = [(int(i), int(k)) for i, k in pairs]
        self._forget()

    def _forget(self) -> None:
        self._packed, self._fused, self._fused_off = None, None, False

    # ------------------------------------------------------------------ evaluation
    def pair_states(self, q: np.ndarray) -> list[PairState]:
        """Every pair's contact at ``q`` (self pairs first, then obstacle pairs)."""
        cols = self.geometry.colliders
        poses = self.geometry.place(q).poses
        out = []
        for i, j in self.self_pairs:
            c = distance(cols[i].shape, poses[i], cols[j].shape, poses[j])
            out.append(PairState(cols[i].link, cols[j].link, c))
        for i, k in self.obstacle_pairs:
            ob = self.obstacles[k]
            c = distance(cols[i].shape, poses[i], ob.shape, ob.pose)
            out.append(PairState(cols[i].link, ob.name, c))
        return out

    def min_distance(self, q: np.ndarray) -> float:
        """The smallest signed distance [m] over every pair at ``q`` (``inf`` with none)."""
        states = self.pair_states(q)
        return min((s.contact.d for s in states), default=float("inf"))

    def approach_bound(self, d: float, dt: float, a_brake: float | None = None) -> float:
        """The largest approach speed ``−ḋ`` [m/s] allowed at distance ``d`` [m] (module doc):
        ``min(ξ g/dt, D⁻¹(g))`` for ``g = d − d_min ≥ 0`` (``D⁻¹`` at ``a_brake``, default the
        limit's), ``ξ g/dt`` (a separation) below
        (:func:`qpik.compiled.collision_kernels.approach_bound`)."""
        bound = kernels.plain_run().approach_bound
        a = self.a_brake if a_brake is None else float(a_brake)
        return float(bound(float(d), self.d_min, self.gain, a, float(dt)))

    def _arrays(self) -> dict[str, Any]:
        """The colliders', obstacles' shapes and pairs' arrays for the kernel (built on first
        use; an obstacle's shape is fixed, its pose and twist are read every step)."""
        if self._packed is None:
            self._packed = {
                "self": np.array(self.self_pairs, dtype=np.int64).reshape(-1, 2),
                "obs": np.array(self.obstacle_pairs, dtype=np.int64).reshape(-1, 2),
                **shape_arrays([c.shape for c in self.geometry.colliders]),
                "body": np.array([c.body for c in self.geometry.colliders], dtype=np.int64),
                "obstacles": shape_arrays([o.shape for o in self.obstacles]),
            }
        return self._packed

    def compute(self, robot: Any, q: np.ndarray, dt: float) -> LimitRows:
        """The rows ``G v ≤ h`` of the pairs within ``d_influence`` at ``q`` (module doc):
        with the kernels of :mod:`qpik.compiled` when every pair is a primitive pair of them
        (``compiled``; in one call on a DH or URDF chain), else in numpy."""
        rows = self._fused_rows(q, None, dt)
        if rows is not None:
            return rows
        placed = self.geometry.place(q)
        if self.compiled is not None:
            rows = self._kernel_rows(placed, dt)
            if rows is not None:
                return rows
        return self._numpy_rows(placed, dt)

    def _fused_rows(self, q: object, v: object, dt: float) -> LimitRows | None:
        """:meth:`fused_arrays` as new arrays (``None`` where the placed path must run)."""
        out = self.fused_arrays(q, v, dt)
        return None if out is None else LimitRows(out[0].copy(), out[1].copy())

    def fused_arrays(self, q: object, v: object, dt: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The rows ``(G, h)`` at ``q`` (n,) float64 from
        :func:`qpik.compiled.collision_step.collision_step` (frames, pairs, bounds, cut and the
        braking-path rows along the previous command ``v`` (n,) float64 when not ``None``, in
        one call), as views of the limit's buffers that the next call overwrites (for the
        compiled steps, :func:`qpik.limits.stacked.compiled_rows`); ``None`` where the placed
        path must run (no kernels, another robot, a pair the kernels do not take, an input to
        validate there)."""
        fused = self._fused
        if fused is None:
            if self._step_run is None or self._fused_off:
                return None
            fused = self._fused = self._make_fused()
            if fused is None:
                self._fused_off = True
                return None
        n = fused.n
        if q.__class__ is not np.ndarray or q.dtype is not _F64 or q.shape != (n,):
            return None
        if v is None:
            v = fused.zeros
        elif v.__class__ is not np.ndarray or v.dtype is not _F64 or v.shape != (n,):
            return None
        params = (self.d_min, self.d_influence, self.gain, self.a_brake, self.brake_samples)
        if params != fused.params:  # changed since the arrays were packed
            fused.set_params(params)
        count = fused.rows(q, v, self.obstacles, float(dt))
        if count == collision_step.NOT_PRIMITIVE:
            self._fused, self._fused_off = None, True
            return None
        if count < 0:
            return None  # a non-finite state: the placed path validates it and raises
        return fused.G[:count], fused.h[:count]

    def _make_fused(self) -> collision_step.CompiledRows | None:
        robot = self.geometry.robot
        if isinstance(robot, DHChain):
            kin: Any = DHArrays.from_chain(robot)
        elif isinstance(robot, TreeChain):
            kin = TreeArrays.from_chain(robot)
        else:
            return None
        a = self._arrays()
        geom = {**a, "offset": np.array([c.offset for c in self.geometry.colliders])}
        geom["offset"] = np.ascontiguousarray(geom["offset"].reshape(-1, 4, 4), dtype=float)
        v_max, a_max = self._v_max(robot.n), self._a_max(robot.n)
        settings = (self._ramp(robot.n), self.d_min, self.d_influence, self.gain, self.a_brake,
                    self.brake_samples)  # fmt: skip
        return collision_step.CompiledRows(kin, geom, self._step_run, v_max, a_max, settings)

    def _kernel_rows(self, placed: Placed, dt: float) -> LimitRows | None:
        """The kernel's rows (``None``: a pair the kernel does not take)."""
        n, p = placed.frames.n, len(self.self_pairs) + len(self.obstacle_pairs)
        G, h, dist = np.empty((p, n)), np.empty(p), np.empty(p)
        rows = self.compiled.collision_rows(
            *self._pair_args(placed), self.d_min, self.d_influence, self.gain, self.a_brake, dt,
            self._v_max(n), self._a_max(n), G, h, dist,
        )  # fmt: skip
        if rows < 0:
            return None
        return LimitRows(G[:rows], h[:rows])

    def compute_with_velocity(
        self, robot: Any, q: np.ndarray, v_prev: np.ndarray, dt: float
    ) -> LimitRows:
        """:meth:`compute`'s rows, then the braking-path rows along the previous command
        ``v_prev`` (n,) [rad/s] (module doc, :meth:`braking_rows`); at ``v_prev = 0``
        :meth:`compute`'s rows alone."""
        rows = self._fused_rows(q, v_prev, dt)
        if rows is not None:
            return rows
        base = self.compute(robot, q, dt)
        v = check_vector("v_prev", v_prev, base.G.shape[1])
        if not np.any(v) or self.brake_samples == 0:
            return base
        brake = self.braking_rows(np.asarray(q, dtype=float), v, dt)
        return LimitRows(np.vstack([base.G, brake.G]), np.concatenate([base.h, brake.h]))

    def braking_rows(self, q: np.ndarray, v: np.ndarray, dt: float) -> LimitRows:
        """The braking-path rows (module doc) at ``q`` (n,) from the command ``v`` (n,)
        [rad/s]: the samples of :func:`qpik.compiled.collision_kernels.brake_point`, every
        pair's contact there (the kernels' ``pair_rows`` on the placed frames when every pair
        is a primitive pair of them, else numpy with coal), the closest per pair
        (``keep_closest``), its row (``brake_rows``), in pair order."""
        run = kernels.plain_run() if self.compiled is None else self.compiled
        n = q.shape[0]
        a_max, ramp = self._a_max(n), self._ramp(n)
        p = len(self.self_pairs) + len(self.obstacle_pairs)
        d_best, t_best, G_best = np.full(p, np.inf), np.zeros(p), np.zeros((p, n))
        qs, D = np.empty(n), np.empty(n)
        count = self.brake_samples
        for s in range(count):
            t_s = run.brake_point(q, v, dt, ramp, a_max, (s + 1.0) / count, qs, D)
            placed = self.geometry.place(qs)
            got = None if self.compiled is None else self._kernel_contacts(placed)
            G_s, d_s = got if got is not None else self._pair_contacts(placed)[:2]
            run.keep_closest(G_s, d_s, D, t_s, d_best, t_best, G_best)
        G, h = np.empty((p, n)), np.empty(p)
        rows = run.brake_rows(G_best, d_best, t_best, v, self.d_min, self.d_influence, G, h, 0)
        return LimitRows(G[:rows], h[:rows])

    def _kernel_contacts(self, placed: Placed) -> tuple[np.ndarray, np.ndarray] | None:
        """Every pair's row (p, n) and distance (p,) from the kernels' ``pair_rows`` on the
        placed frames, the obstacles where they are; ``None``: a pair they do not take."""
        n, p = placed.frames.n, len(self.self_pairs) + len(self.obstacle_pairs)
        G, dist, extra = np.empty((p, n)), np.empty(p), np.empty(p)
        ok = self.compiled.pair_rows(*self._pair_args(placed), G, dist, extra)
        return (G, dist) if ok else None

    def _pair_args(self, placed: Placed) -> tuple[Any, ...]:
        """The kernels' pair arguments (``pair_rows``, ``collision_rows``) at the placed frames:
        the colliders' poses and frames, shapes and pairs, the obstacles' current poses and
        twists, shapes and pairs."""
        a, f, m = self._arrays(), placed.frames, len(self.obstacles)
        obs = a["obstacles"]
        obs_pose = np.array([o.pose for o in self.obstacles]).reshape(m, 4, 4)
        obs_twist = np.array([o.twist for o in self.obstacles]).reshape(m, 6)
        return (placed.poses, f.axes, f.points, f.prismatic.astype(float), a["body"], a["kind"],
                a["radius"], a["half"], a["ext"], a["self"], obs_pose, obs_twist, obs["kind"],
                obs["radius"], obs["half"], obs["ext"], a["obs"])  # fmt: skip

    def _ramp(self, n: int) -> float:
        """The jerk ramp ``c = max_j a_max,j / (2 j_max,j)`` [s] the braking path waits before
        it decelerates (0 without finite jerk limits): from zero acceleration, braking at
        ``a_max`` under ``j_max`` travels about ``v c`` more than braking at once."""
        a_max = self._a_max(n)
        j_max = np.asarray(getattr(self.geometry.robot.limits, "j_max", np.inf), dtype=float)
        j_max = j_max if j_max.shape == (n,) else np.full(n, np.inf)
        ok = np.isfinite(a_max) & np.isfinite(j_max) & (j_max > 0)
        return float(np.max(0.5 * a_max[ok] / j_max[ok])) if np.any(ok) else 0.0

    def _v_max(self, n: int) -> np.ndarray:
        v_max = np.asarray(self.geometry.robot.limits.v_max, dtype=float)
        return v_max if v_max.shape == (n,) else np.full(n, np.inf)

    def _a_max(self, n: int) -> np.ndarray:
        a_max = np.asarray(self.geometry.robot.limits.a_max, dtype=float)
        return a_max if a_max.shape == (n,) else np.full(n, np.inf)

    def _pair_contacts(self, placed: Placed) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every pair's row ``nᵀ(J_a − J_b)`` (p, n), distance (p,) and obstacle term
        ``nᵀ ṗ_obs`` (p,) at the placed configuration, in numpy (:func:`distance`, coal for
        the pairs without a closed form)."""
        cols = self.geometry.colliders
        poses, frames = placed.poses, placed.frames
        p = len(self.self_pairs) + len(self.obstacle_pairs)
        G, dist, extra = np.zeros((p, frames.n)), np.empty(p), np.zeros(p)
        for m, (i, j) in enumerate(self.self_pairs):
            c = distance(cols[i].shape, poses[i], cols[j].shape, poses[j])
            ja, jb = (
                frames.point_jacobian(cols[i].body, c.pa),
                frames.point_jacobian(cols[j].body, c.pb),
            )
            G[m], dist[m] = c.n @ (ja - jb), c.d
        for m, (i, k) in enumerate(self.obstacle_pairs, start=len(self.self_pairs)):
            ob = self.obstacles[k]
            c = distance(cols[i].shape, poses[i], ob.shape, ob.pose)
            G[m], dist[m] = c.n @ frames.point_jacobian(cols[i].body, c.pa), c.d
            extra[m] = float(c.n @ ob.point_velocity(c.pb))
        return G, dist, extra

    def _numpy_rows(self, placed: Placed, dt: float) -> LimitRows:
        G_all, dist, extra = self._pair_contacts(placed)
        n = placed.frames.n
        G, h = np.empty(G_all.shape), np.empty(G_all.shape[0])
        rows = kernels.plain_run().finish_rows(
            G_all, dist, extra, self.d_min, self.d_influence, self.gain, self.a_brake, dt,
            self._v_max(n), self._a_max(n), G, h,
        )  # fmt: skip
        return LimitRows(G[:rows].reshape(rows, n), h[:rows])
