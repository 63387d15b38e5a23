r"""A :class:`~qpik.limits.CollisionLimit`'s whole step in one kernel call (compiled with numba,
else plain Python): the robot's body frames from its packed kinematics, the colliders' world
poses, every pair's contact and row (:func:`qpik.compiled.collision_kernels.pair_rows`), the
right-hand sides and the distance cut (:func:`~qpik.compiled.collision_kernels.finish_rows`),
and the braking-path rows along the previous command
(:func:`~qpik.compiled.collision_kernels.brake_rows`).

:func:`collision_step` runs, at ``q`` (n,) with the previous command ``v`` (n,):

1. the body frames (:mod:`qpik.robots.frames`) of a DH chain (:func:`dh_frames_kernel`, the
   formulas of :meth:`qpik.robots.DHChain.body_frames`) or of a URDF tree chain
   (:func:`qpik.compiled.frames_kernels.tree_frames_kernel`), and the colliders' poses
   ``T_body · offset``;
2. every pair's row ``G_m``, distance and obstacle term;
3. the rows within ``d_influence`` (or whose bound a command inside the velocity limits could
   reach), in pair order;
4. when ``v ≠ 0``: the joint box's braking from ``v`` sampled at ``samples`` times
   (:func:`~qpik.compiled.collision_kernels.brake_point`), every pair's contact there (the
   obstacles where they are now), and one braking-path row per pair whose closest
   sample is within ``d_influence`` (``docs/design.md`` §13), in pair order after the rows of
   3.

No Python runs per pair: the per-cycle cost of the limit is this call and the copy of the
obstacles' poses. Its result is the one :class:`~qpik.limits.CollisionLimit` computes from
:meth:`~qpik.collision.RobotGeometry.place` and :func:`~qpik.compiled.collision_kernels.
collision_rows` (the tests compare the three runs: compiled, plain, numpy).
"""

from __future__ import annotations

import functools
import sys
from types import SimpleNamespace
from typing import Any

import numpy as np

from . import box as _box
from . import collision_kernels as _ck
from . import frames_kernels as _fk
from .collision_kernels import (
    brake_point,
    brake_rows,
    finish_rows,
    keep_closest,
    pair_rows,
)
from .frames_kernels import tree_frames_kernel
from .jit import jit, plain_namespace

KIND_DH, KIND_TREE = 0, 1  # the robot's kinematics in :func:`collision_step`
BAD_STATE = -2  # a non-finite q or v: the caller validates and raises
NOT_PRIMITIVE = -1  # a pair this kernel does not handle: the caller runs the numpy path


@jit()
def dh_frames_kernel(q, d, a, ca, sa, offset, modified, base, poses, axes, points):
    """Fill ``poses`` (n + 1, 4, 4), ``axes``, ``points`` (n, 3) of a DH chain at ``q`` (n,):
    ``poses[0] = base``, ``poses[i + 1] = poses[i] · T_i(q_i + offset_i)`` (standard
    ``Rz Tz Tx Rx``, modified ``Rx Tx Rz Tz``); joint ``i`` turns about ``z`` of frame ``i``
    (standard) or ``i + 1`` (modified)."""
    n = q.shape[0]
    link = np.zeros((4, 4))
    for r in range(4):
        for c in range(4):
            poses[0, r, c] = base[r, c]
    for i in range(n):
        ct, st = np.cos(q[i] + offset[i]), np.sin(q[i] + offset[i])
        di, ai, cai, sai = d[i], a[i], ca[i], sa[i]
        if modified:
            link[0, 0], link[0, 1], link[0, 2], link[0, 3] = ct, -st, 0.0, ai
            link[1, 0], link[1, 1], link[1, 2], link[1, 3] = st * cai, ct * cai, -sai, -di * sai
            link[2, 0], link[2, 1], link[2, 2], link[2, 3] = st * sai, ct * sai, cai, di * cai
        else:
            link[0, 0], link[0, 1], link[0, 2], link[0, 3] = ct, -st * cai, st * sai, ai * ct
            link[1, 0], link[1, 1], link[1, 2], link[1, 3] = st, ct * cai, -ct * sai, ai * st
            link[2, 0], link[2, 1], link[2, 2], link[2, 3] = 0.0, sai, cai, di
        link[3, 3] = 1.0
        for r in range(4):
            for c in range(4):
                acc = 0.0
                for k in range(4):
                    acc += poses[i, r, k] * link[k, c]
                poses[i + 1, r, c] = acc
        carrier = i + 1 if modified else i
        for r in range(3):
            axes[i, r] = poses[carrier, r, 2]
            points[i, r] = poses[carrier, r, 3]


@jit()
def place_colliders(q, kin, dh, modified, base, fixed, axis, prismatic, body, offset,
                    frames, axes, points, col_poses):  # fmt: skip
    """The body frames at ``q`` into ``frames``, ``axes``, ``points`` and the colliders' world
    poses ``frames[body_c] · offset_c`` into ``col_poses`` (k, 4, 4). ``kin``: ``KIND_DH``
    (``dh`` (5, n): ``d, a, cos α, sin α, offset``, ``modified``, ``base``) or ``KIND_TREE``
    (``fixed``, ``axis``, ``prismatic``)."""
    if kin == KIND_DH:
        dh_frames_kernel(q, dh[0], dh[1], dh[2], dh[3], dh[4], modified, base, frames, axes,
                         points)  # fmt: skip
    else:
        tree_frames_kernel(q, fixed, axis, prismatic, frames, axes, points)
    for c in range(body.shape[0]):
        b = body[c]
        for r in range(4):
            for k in range(4):
                acc = 0.0
                for j in range(4):
                    acc += frames[b, r, j] * offset[c, j, k]
                col_poses[c, r, k] = acc


@jit()
def collision_step(
    q, v, ramp, kin, dh, modified, base, fixed, axis, prismatic, body, offset,
    kind, radius, half, ext, pairs, obs_pose, obs_twist, obs_kind, obs_radius, obs_half,
    obs_ext, obs_pairs, d_min, d_influence, gain, a_brake, samples, dt, v_max, a_max,
    frames, axes, points, col_poses, G_all, G_s, G_best, dist, extra, dist_s, d_best, t_best,
    qs, D, G, h,
):  # fmt: skip
    """The rows of a collision limit at ``q`` (module doc) into ``G`` (2p, n), ``h`` (2p,);
    every pair's distance into ``dist`` (p,). Returns the number of rows, ``NOT_PRIMITIVE``
    or ``BAD_STATE``. ``v`` (n,) the previous command (zeros: no braking-path rows),
    ``ramp`` [s] the jerk ramp and ``samples`` the number of samples of the braking path
    (:func:`~qpik.compiled.collision_kernels.brake_point`); the geometry and pair arrays are
    :func:`~qpik.compiled.collision_kernels.collision_rows`'; ``frames`` .. ``D`` are scratch
    of the shapes of :func:`place_colliders`, (p, n), (p,) for the pairs and (n,) (after a
    call with ``v ≠ 0`` the frames are those of the last sample)."""
    n = q.shape[0]
    moving = False
    for j in range(n):
        if not (np.isfinite(q[j]) and np.isfinite(v[j])):
            return BAD_STATE
        if v[j] != 0.0:
            moving = True
    place_colliders(q, kin, dh, modified, base, fixed, axis, prismatic, body, offset, frames,
                    axes, points, col_poses)  # fmt: skip
    if not pair_rows(col_poses, axes, points, prismatic, body, kind, radius, half, ext, pairs,
                     obs_pose, obs_twist, obs_kind, obs_radius, obs_half, obs_ext, obs_pairs,
                     G_all, dist, extra):  # fmt: skip
        return NOT_PRIMITIVE
    rows = finish_rows(G_all, dist, extra, d_min, d_influence, gain, a_brake, dt, v_max, a_max,
                       G, h)  # fmt: skip
    if not moving:
        return rows
    p = G_all.shape[0]
    for m in range(p):
        d_best[m] = np.inf
    count = int(samples)
    for s in range(count):
        t_s = brake_point(q, v, dt, ramp, a_max, (s + 1.0) / count, qs, D)
        place_colliders(qs, kin, dh, modified, base, fixed, axis, prismatic, body, offset,
                        frames, axes, points, col_poses)  # fmt: skip
        pair_rows(col_poses, axes, points, prismatic, body, kind, radius, half, ext, pairs,
                  obs_pose, obs_twist, obs_kind, obs_radius, obs_half, obs_ext, obs_pairs, G_s,
                  dist_s, extra)  # fmt: skip
        keep_closest(G_s, dist_s, D, t_s, d_best, t_best, G_best)
    return brake_rows(G_best, d_best, t_best, v, d_min, d_influence, G, h, rows)


#: header of the packed integer array of :func:`collision_step_packed`
HEADER = 7  # kin, modified, n, k (colliders), m (obstacles), p1 (self pairs), p2 (obstacle pairs)
SETTINGS = 6  # ramp, d_min, d_influence, gain, a_brake, samples: the head of the float array


@jit()
def layout(n, k, m, p):
    """Offsets into the packed arrays of :func:`collision_step_packed` for ``n`` joints, ``k``
    colliders, ``m`` obstacles, ``p`` pairs: of the float array ``dh`` (5n), ``base`` (16),
    ``fixed`` (16(n + 1)), ``axis`` (3n), ``prismatic`` (n), ``offset`` (16k), ``radius``,
    ``half`` (k), ``ext`` (3k), ``obs_radius``, ``obs_half`` (m), ``obs_ext`` (3m), ``v_max``,
    ``a_max`` (n), its size; of the scratch ``frames`` (16(n + 1)), ``axes``, ``points`` (3n),
    ``col_poses`` (16k), ``G_all``, ``G_s``, ``G_best`` (pn), ``dist``, ``extra``, ``dist_s``,
    ``d_best``, ``t_best`` (p), ``qs``, ``D`` (n), its size."""
    f = np.empty(16, np.int64)
    sizes = (5 * n, 16, 16 * (n + 1), 3 * n, n, 16 * k, k, k, 3 * k, m, m, 3 * m, n, n)
    at = SETTINGS
    for i in range(14):
        f[i] = at
        at += sizes[i]
    f[14] = at
    s = np.empty(16, np.int64)
    scratch = (16 * (n + 1), 3 * n, 3 * n, 16 * k, p * n, p * n, p * n, p, p, p, p, p, n, n)
    at = 0
    for i in range(14):
        s[i] = at
        at += scratch[i]
    s[14] = at
    return f, s


@jit()
def collision_step_packed(q, v, dt, gi, gf, obs_pose, obs_twist, scratch, G, h):
    """:func:`collision_step` on packed arrays (one call from Python with ten arguments):
    ``gi`` int64 (:data:`HEADER`, then ``body``, ``kind`` (k), ``obs_kind`` (m), the self
    pairs (2 p1) and the obstacle pairs (2 p2)), ``gf`` float64 (the :data:`SETTINGS`, then
    the arrays of :func:`layout`), ``scratch`` float64 (:func:`layout`); ``obs_pose`` (m, 4,
    4), ``obs_twist`` (m, 6) the obstacles' current state, ``G`` (p, n), ``h`` (p,) out."""
    kin, modified, n, k, m, p1, p2 = gi[0], gi[1] != 0, gi[2], gi[3], gi[4], gi[5], gi[6]
    p = p1 + p2
    f, s = layout(n, k, m, p)
    a = HEADER
    body, kind, obs_kind = gi[a : a + k], gi[a + k : a + 2 * k], gi[a + 2 * k : a + 2 * k + m]
    a += 2 * k + m
    pairs = gi[a : a + 2 * p1].reshape((p1, 2))
    obs_pairs = gi[a + 2 * p1 : a + 2 * p].reshape((p2, 2))
    return collision_step(
        q, v, gf[0], kin, gf[f[0] : f[1]].reshape((5, n)), modified,
        gf[f[1] : f[2]].reshape((4, 4)), gf[f[2] : f[3]].reshape((n + 1, 4, 4)),
        gf[f[3] : f[4]].reshape((n, 3)), gf[f[4] : f[5]], body,
        gf[f[5] : f[6]].reshape((k, 4, 4)), kind, gf[f[6] : f[7]], gf[f[7] : f[8]],
        gf[f[8] : f[9]].reshape((k, 3)), pairs, obs_pose, obs_twist, obs_kind,
        gf[f[9] : f[10]], gf[f[10] : f[11]], gf[f[11] : f[12]].reshape((m, 3)), obs_pairs,
        gf[1], gf[2], gf[3], gf[4], gf[5], dt, gf[f[12] : f[13]], gf[f[13] : f[14]],
        scratch[s[0] : s[1]].reshape((n + 1, 4, 4)), scratch[s[1] : s[2]].reshape((n, 3)),
        scratch[s[2] : s[3]].reshape((n, 3)), scratch[s[3] : s[4]].reshape((k, 4, 4)),
        scratch[s[4] : s[5]].reshape((p, n)), scratch[s[5] : s[6]].reshape((p, n)),
        scratch[s[6] : s[7]].reshape((p, n)), scratch[s[7] : s[8]], scratch[s[8] : s[9]],
        scratch[s[9] : s[10]], scratch[s[10] : s[11]], scratch[s[11] : s[12]],
        scratch[s[12] : s[13]], scratch[s[13] : s[14]], G, h,
    )  # fmt: skip


@functools.cache
def plain_run() -> SimpleNamespace:
    """The kernels of this module as plain Python, all the way down."""
    return plain_namespace([_box, _ck, _fk, sys.modules[__name__]])


def compiled_run() -> SimpleNamespace:
    """The kernels as numba compiles them (plain Python without numba)."""
    return SimpleNamespace(
        collision_step=collision_step,
        collision_step_packed=collision_step_packed,
        layout=layout,
        dh_frames_kernel=dh_frames_kernel,
        place_colliders=place_colliders,
    )


class CompiledRows:
    """The packed arrays and buffers of one limit's :func:`collision_step_packed` (made once).

    Parameters
    ----------
    kinematics : DHArrays or TreeArrays
        The robot's packed kinematics (:mod:`qpik.compiled.chain_arrays`).
    geometry : dict
        ``body`` (k,) int64, ``offset`` (k, 4, 4), ``kind``, ``radius``, ``half`` (k,),
        ``ext`` (k, 3), ``self`` (p1, 2) and ``obs`` (p2, 2) int64 pairs, ``obstacles`` the
        obstacles' shape arrays (:func:`qpik.collision.shapes.shape_arrays`).
    run : SimpleNamespace
        :func:`compiled_run` or :func:`plain_run`.
    v_max, a_max : (n,) arrays
        The joint velocity [rad/s] and acceleration [rad/s²] limits the bounds read.
    settings : sequence of float
        ``ramp, d_min, d_influence, gain, a_brake, samples`` (:func:`collision_step`).

    After :meth:`rows`, ``G[:count]``, ``h[:count]`` are the rows and ``dist`` (p,) every
    pair's distance at ``q``.
    """

    def __init__(
        self,
        kinematics: Any,
        geometry: dict[str, Any],
        run: SimpleNamespace,
        v_max: np.ndarray,
        a_max: np.ndarray,
        settings: Any,
    ) -> None:
        kin, g, o = kinematics, geometry, geometry["obstacles"]
        n, k, m = int(kin.n), g["body"].shape[0], o["kind"].shape[0]
        p1, p2 = g["self"].shape[0], g["obs"].shape[0]
        p = p1 + p2
        self.n, self.fn = n, run.collision_step_packed
        tree = hasattr(kin, "fixed")
        if tree:
            dh, modified, base = np.zeros((5, n)), False, np.eye(4)
            fixed, axis, prismatic = kin.fixed, kin.axis, kin.prismatic
        else:
            dh = np.array((kin.d, kin.a, kin.cos_alpha, kin.sin_alpha, kin.offset), dtype=float)
            modified, base = bool(kin.modified), kin.base
            fixed, axis, prismatic = np.zeros((n + 1, 4, 4)), np.zeros((n, 3)), np.zeros(n)
        header = [KIND_TREE if tree else KIND_DH, int(modified), n, k, m, p1, p2]
        ints = (header, g["body"], g["kind"], o["kind"], g["self"].ravel(), g["obs"].ravel())
        self.gi = np.concatenate([np.asarray(x, dtype=np.int64).ravel() for x in ints])
        floats = (settings, dh, base, fixed, axis, prismatic, g["offset"], g["radius"],
                  g["half"], g["ext"], o["radius"], o["half"], o["ext"], v_max, a_max)  # fmt: skip
        self.gf = np.concatenate([np.asarray(x, dtype=float).ravel() for x in floats])
        f, s = run.layout(n, k, m, p)
        assert self.gf.shape[0] == f[14] and len(settings) == SETTINGS
        self.scratch = np.zeros(int(s[14]))
        self.dist = self.scratch[s[7] : s[8]]
        self.G, self.h = np.empty((2 * p, n)), np.empty(2 * p)
        self.obs_pose, self.obs_twist = np.zeros((m, 4, 4)), np.zeros((m, 6))
        self.zeros = np.zeros(n)
        self._seen: list[Any] = [None] * (2 * m)
        self.params = tuple(float(x) for x in settings[1:6])

    def set_params(self, params: tuple[float, ...]) -> None:
        """New ``d_min, d_influence, gain, a_brake, samples`` (the settings' second to
        sixth)."""
        self.gf[1:6] = params
        self.params = tuple(float(x) for x in params)

    def rows(self, q: np.ndarray, v: np.ndarray, obstacles: Any, dt: float) -> int:
        """:func:`collision_step_packed` at ``q``, ``v`` (n,) float64, the obstacles' current
        poses and twists and the step ``dt`` [s]; its count (rows in ``G``, ``h``) or code."""
        seen = self._seen  # the pose and twist arrays last copied (read-only: replaced)
        for k, ob in enumerate(obstacles):
            pose, twist = ob.pose, ob.twist
            if pose is not seen[2 * k] or twist is not seen[2 * k + 1]:
                self.obs_pose[k], self.obs_twist[k] = pose, twist
                seen[2 * k], seen[2 * k + 1] = pose, twist
        return int(self.fn(q, v, dt, self.gi, self.gf, self.obs_pose, self.obs_twist,
                           self.scratch, self.G, self.h))  # fmt: skip
