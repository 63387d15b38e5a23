r"""The cascade of :class:`qpik.hierarchy.Cascade` for any number of levels, in one kernel.

:func:`advance_kernel` (the entry called from Python: :func:`levels_advance`) runs
:meth:`~qpik.hierarchy.Cascade.weighted` and :meth:`~qpik.hierarchy.Cascade.strict` on a
buffer ``ws`` (:func:`levels_size`) as a sequence of QPs: each call assembles the next QP into
its block of ``ws`` and returns :data:`SOLVE` (the block's index in ``ws[QP_INDEX]``, its
variables and rows in ``ws[DIMS]``, ``ws[ROWS]``), reads the solution the caller wrote into
that block's ``x`` on the next call, and ends with :data:`DONE` (the command in
:func:`scratch_views`' ``v_bar``, the scale ``s`` in ``ws[SCALE]``) or :data:`FAILED` (the
block whose point was unusable in ``ws[FAILED_QP]``). The steps, in the order of
:mod:`qpik.hierarchy`:

1. stage 1, or the weighted level: :func:`~qpik.compiled.qp_kernels.weighted_qp_kernel` on the
   first level's rows (``b + b_s`` with a scalable part), the box and the limit rows
   ``h_lo ≤ G v ≤ h``; with a scalable part and a joint within ``ACTIVE_TOL`` of the box, the
   scaled QP (variable ``s ∈ [0, 1]``, ``ε = max(strict_regularization, 1e-7)``)
   (:meth:`~qpik.hierarchy.Cascade.first`);
2. strict: the snapped solution ``v̄``; then for each lower level, and last the ``z`` stage
   (``min ½‖v − z‖²``, if ``z`` is given), the keep rule on the stacked upper ``kept`` rows,
   the stage in ``y`` (``v = v̄ + N y``), its rows, the centre check, the solve, the lift, the
   box check and the snap (:mod:`qpik.compiled.strict_kernels`).

A lower stage's ``d ≤ n`` variables and live rows are padded to ``n`` variables (``P_jj = 1``,
``c_j = 0``, no row) and ``n + p`` rows that cannot bind, so one fixed-size QP block per stage
holds it; a caller solving it with another solver takes the leading ``d`` variables and live
rows, the QP of :func:`qpik.qp.level_qp` itself. :func:`levels_daqp` is the whole cascade with
daqp's C routines (:mod:`qpik.compiled.daqp_direct`) on one workspace per QP block.

Inputs: the levels' stacked rows ``A`` (M, n), ``b`` (M,) and ``kept`` (M, n) (``W^{1/2} A``),
level ``k`` the rows ``offsets[k]:offsets[k + 1]`` with its own weight ``W`` block
(``wflags[k]``, ``W`` (M, M) block diagonal, or (0, 0)); the first level's scalable part ``u_s``
(M_0,) (length 0: none); ``z`` (n,) (length 0: none); ``G`` (p, n), ``h`` (p,), ``h_lo`` (p,)
(length 0: ``−inf``); the box ``lo, hi`` (n,) [rad/s]; ``params`` :data:`PARAMS`.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from . import daqp_direct
from .general_kernels import DAQP_INF, daqp_solve
from .general_kernels import qp_views as block_views
from .jit import COMPILE_ERRORS, entry, jit
from .polish_kernels import POLISHED, polish_kernel
from .qp_kernels import ACTIVE_TOL, BOX_VIOLATION_TOL, weighted_qp_kernel
from .strict_kernels import (
    LOWER_REGULARIZATION,
    SLAB_WIDTH,
    TASK_TOL,
    center_is_optimal_kernel,
    in_box_kernel,
    keep_kernel,
    lift_kernel,
    project_kernel,
    snap_kernel,
    stage_rows_kernel,
)

#: ``params``: [damping λ [m], strict_regularization ε, scale_weight, strict (0/1)]
PARAMS = 4
# the header of ws: shape, then the state between calls
N_, P_, STAGES, M_, K_, M0_ = 0, 1, 2, 3, 4, 5
PHASE, STAGE, DIMS, ROWS, SCALE, SOLVED, FAILED_QP, QP_INDEX = 6, 7, 8, 9, 10, 11, 12, 13
HEADER = 16
# phases
START, FIRST, SCALED, LOWER = 0, 1, 2, 3
# return codes
DONE, SOLVE, FAILED = 0, 1, -1


@jit()
def _block_size(nv, rows):
    """One QP block: ``P`` (nv, nv), ``c`` (nv,), ``A`` (rows, nv), ``lo, hi`` (nv + rows,),
    ``x`` (nv,), ``lam`` (nv + rows,)."""
    return nv * nv + nv + rows * nv + 3 * (nv + rows) + nv


@jit()
def levels_size(n, p, stages, m, m0):
    """Length of ``ws`` for ``n`` joints, ``p`` limit rows, ``stages`` lower stages and ``m``
    level rows in all (``m0`` in the first level)."""
    qps = _block_size(n, p) + _block_size(n + 1, p) + stages * _block_size(n, n + p)
    scratch = n * n + 5 * n + m * n + m + m0
    return HEADER + qps + scratch


@jit()
def qp_views(ws, index):
    """``(P, c, A, lo, hi, x, lam)`` of QP block ``index``: 0 the first stage (``n``
    variables, ``p`` rows), 1 the scaled one (``n + 1``, ``p``), ``1 + k`` lower stage ``k``
    (``n``, ``n + p``)."""
    n, p = int(ws[N_]), int(ws[P_])
    o = HEADER
    nv, rows = n, p
    if index >= 1:
        o += _block_size(n, p)
        nv = n + 1
    if index >= 2:
        o += _block_size(n + 1, p) + (index - 2) * _block_size(n, n + p)
        nv, rows = n, n + p
    return block_views(ws, o, nv, rows)


@jit()
def scratch_views(ws):
    """``(N, width, v_bar, v_k, z_y, zeros, aN, r, b_full)``: the keep rule's basis and
    half-widths, the stage centre (the command at the end), the lifted point, the stage's
    ``z`` in ``y``, ``n`` zeros, the stage task in ``y`` (M, n) and (M,), and the first level's
    ``b + b_s`` (M_0,)."""
    n, p, stages, m, m0 = int(ws[N_]), int(ws[P_]), int(ws[STAGES]), int(ws[M_]), int(ws[M0_])
    o = HEADER + _block_size(n, p) + _block_size(n + 1, p) + stages * _block_size(n, n + p)
    N = ws[o : o + n * n].reshape((n, n))
    o += n * n  # five (n,) vectors, then aN, r, b_full (no list: a list allocates per call)
    width, v_bar, v_k = ws[o : o + n], ws[o + n : o + 2 * n], ws[o + 2 * n : o + 3 * n]
    z_y, zeros = ws[o + 3 * n : o + 4 * n], ws[o + 4 * n : o + 5 * n]
    o += 5 * n
    aN = ws[o : o + m * n].reshape((m, n))
    o += m * n
    r = ws[o : o + m]
    o += m
    b_full = ws[o : o + m0]
    return N, width, v_bar, v_k, z_y, zeros, aN, r, b_full


@jit()
def _point_ok(x, lo, hi):
    """``x`` finite and within ``BOX_VIOLATION_TOL`` of ``[lo, hi]`` (``run_solver``'s test)."""
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return in_box_kernel(x, lo, hi, BOX_VIOLATION_TOL)


@jit()
def _limit_rows(A, lo, hi, G, h, h_lo, nv):
    """The limit rows ``h_lo ≤ G v ≤ h`` as rows ``nv..`` of a block (a zero column for ``s``)."""
    n = G.shape[1]
    for r in range(G.shape[0]):
        for j in range(nv):
            A[r, j] = G[r, j] if j < n else 0.0
        lo[nv + r] = h_lo[r] if h_lo.shape[0] > 0 else -np.inf
        hi[nv + r] = h[r]


@jit()
def _first(A, b, W, wflags, offsets, u_s, z, G, h, h_lo, lo, hi, params, ws):
    """Stage 1 (or the weighted level) into block 0 (:meth:`~qpik.hierarchy.Cascade.first`)."""
    n, m0 = int(ws[N_]), int(ws[M0_])
    strict = params[3] != 0.0
    _N, _w, _vb, _vk, _zy, zeros, _aN, _r, b_full = scratch_views(ws)
    for a in range(m0):
        b_full[a] = b[a] + u_s[a] if u_s.shape[0] > 0 else b[a]
    W0 = W[:m0, :m0] if wflags[0] != 0 else W[:0, :0]
    P, c, Ab, lob, hib, _x, _lam = qp_views(ws, 0)
    reg = params[1] if strict else params[0]
    weighted_qp_kernel(A[:m0], b_full, zeros if strict else z, reg, W0, u_s[:0], 0.0, P, c)
    for i in range(n):
        lob[i], hib[i] = lo[i], hi[i]
    _limit_rows(Ab, lob, hib, G, h, h_lo, n)


@jit()
def _scaled(A, b, W, wflags, u_s, z, G, h, h_lo, lo, hi, params, ws):
    """The scaled QP into block 1: ``b + s b_s``, ``s ∈ [0, 1]``, ``ε = max(ε, 1e-7)``."""
    n, m0 = int(ws[N_]), int(ws[M0_])
    strict = params[3] != 0.0
    zeros = scratch_views(ws)[5]
    W0 = W[:m0, :m0] if wflags[0] != 0 else W[:0, :0]
    P, c, Ab, lob, hib, _x, _lam = qp_views(ws, 1)
    eps = max(params[1], 1e-7)
    weighted_qp_kernel(A[:m0], b[:m0], zeros if strict else z, eps, W0, u_s, params[2], P, c)
    for i in range(n):
        lob[i], hib[i] = lo[i], hi[i]
    lob[n], hib[n] = 0.0, 1.0
    _limit_rows(Ab, lob, hib, G, h, h_lo, n + 1)


@jit()
def _bounded(x, lo, hi):
    """Whether a joint of ``x`` is within ``ACTIVE_TOL`` of a box edge."""
    for i in range(lo.shape[0]):
        if x[i] <= lo[i] + ACTIVE_TOL or x[i] >= hi[i] - ACTIVE_TOL:
            return True
    return False


@jit()
def _lower(k, A, b, kept, W, offsets, wflags, z, G, h, h_lo, lo, hi, params, ws):
    """Lower stage ``k`` into block ``1 + k``; returns ``d`` (0: pinned, -1: the centre is
    optimal) and leaves the live rows in ``ws[ROWS]``."""
    n, levels = int(ws[N_]), int(ws[K_])
    N, width, v_bar, _vk, z_y, zeros, aN, r, _bf = scratch_views(ws)
    upper = offsets[k] if k < levels else offsets[levels]
    d = keep_kernel(kept[:upper], lo, hi, TASK_TOL, SLAB_WIDTH, N, width)
    if d == 0:
        return 0
    if k < levels:
        r0, r1 = offsets[k], offsets[k + 1]
        zk, reg = zeros, max(params[1], LOWER_REGULARIZATION)
        Wk = W[r0:r1, r0:r1] if wflags[k] != 0 else W[:0, :0]
    else:
        r0, r1 = 0, 0
        zk, reg = z, 1.0
        Wk = W[:0, :0]
    m = r1 - r0
    P, c, Ab, lob, hib, _x, _lam = qp_views(ws, 1 + k)
    project_kernel(A[r0:r1], b[r0:r1], N, v_bar, zk, aN[:m], r[:m], z_y)
    weighted_qp_kernel(aN[:m], r[:m], z_y, reg, Wk, zeros[:0], 0.0, P, c)
    for j in range(d, n):  # padding directions: decoupled, y_j = 0
        P[j, j] = 1.0
    live = stage_rows_kernel(
        N, d, width, v_bar, lo, hi, G, h, h_lo, Ab, hib[n:], lob[n:], lob[:n], hib[:n]
    )
    ws[ROWS] = live
    if center_is_optimal_kernel(Ab[:live, :d], hib[n : n + live], lob[n : n + live], c[:d]):
        return -1
    return d


@jit()
def advance_kernel(A, b, kept, W, offsets, wflags, u_s, z, G, h, h_lo, lo, hi, params, ws):
    """The module doc's step: :data:`SOLVE`, :data:`DONE` or :data:`FAILED`."""
    n, stages, levels = int(ws[N_]), int(ws[STAGES]), int(ws[K_])
    strict = params[3] != 0.0
    phase = int(ws[PHASE])
    basis, _w, v_bar, v_k, _zy, _z, _aN, _r, _bf = scratch_views(ws)
    k = 0
    if phase == START:
        _first(A, b, W, wflags, offsets, u_s, z, G, h, h_lo, lo, hi, params, ws)
        ws[PHASE], ws[QP_INDEX], ws[DIMS], ws[ROWS] = FIRST, 0, n, G.shape[0]
        return SOLVE
    if phase == FIRST or phase == SCALED:
        index = 0 if phase == FIRST else 1
        _P, _c, _A, lob, hib, x, _lam = qp_views(ws, index)
        if not _point_ok(x, lob[: x.shape[0]], hib[: x.shape[0]]):
            ws[FAILED_QP] = index
            return FAILED
        if phase == FIRST and u_s.shape[0] > 0 and _bounded(x, lo, hi):
            _scaled(A, b, W, wflags, u_s, z, G, h, h_lo, lo, hi, params, ws)
            ws[PHASE], ws[QP_INDEX], ws[DIMS], ws[ROWS] = SCALED, 1, n + 1, G.shape[0]
            return SOLVE
        ws[SCALE] = 1.0 if phase == FIRST else min(max(x[n], 0.0), 1.0)
        if not strict:
            for i in range(n):
                v_bar[i] = x[i]
            ws[SOLVED] = 1
            return DONE
        snap_kernel(x[:n], lo, hi, v_bar)
        k = 1
    elif phase == LOWER:
        k = int(ws[STAGE])
        d = int(ws[DIMS])
        _P, _c, _A, lob, hib, x, _lam = qp_views(ws, 1 + k)
        if not _point_ok(x[:d], lob[:d], hib[:d]):
            ws[FAILED_QP] = 1 + k
            return FAILED
        lift_kernel(v_bar, basis[:, :d], x[:d], v_k)
        if not in_box_kernel(v_k, lo, hi, BOX_VIOLATION_TOL):
            ws[FAILED_QP] = 1 + k
            return FAILED
        snap_kernel(v_k, lo, hi, v_bar)
        k += 1
    while k <= stages:
        d = _lower(k, A, b, kept, W, offsets, wflags, z, G, h, h_lo, lo, hi, params, ws)
        if d > 0:
            ws[PHASE], ws[STAGE], ws[QP_INDEX], ws[DIMS] = LOWER, k, 1 + k, d
            return SOLVE
        k += 1
    ws[SOLVED] = levels
    return DONE


def _levels_daqp(A, b, kept, W, offsets, wflags, u_s, z, G, h, h_lo, lo, hi, params, ws, handles):
    """:func:`levels_daqp_loop`, the entry called from Python."""
    return levels_daqp_loop(
        A, b, kept, W, offsets, wflags, u_s, z, G, h, h_lo, lo, hi, params, ws, handles
    )


@jit()
def levels_daqp_loop(
    A, b, kept, W, offsets, wflags, u_s, z, G, h, h_lo, lo, hi, params, ws, handles
):
    """:func:`levels_advance` with daqp on workspace ``handles[i]`` for QP block ``i`` (its
    bounds capped at daqp's ``±1e30``); a block daqp does not solve is :data:`FAILED`."""
    while True:
        code = advance_kernel(
            A, b, kept, W, offsets, wflags, u_s, z, G, h, h_lo, lo, hi, params, ws
        )
        if code != SOLVE:
            return code
        index = int(ws[QP_INDEX])
        _P, _c, _A, lob, hib, _x, _lam = qp_views(ws, index)
        for i in range(lob.shape[0]):
            lob[i] = max(lob[i], -DAQP_INF)
            hib[i] = min(hib[i], DAQP_INF)
        if not daqp_solve(handles[index]):
            ws[FAILED_QP] = index
            return FAILED
        _polish(ws, index)


@jit()
def _polish(ws, index):
    """daqp's point of QP block ``index`` polished as :func:`qpik.solvers.finish` polishes it
    on the general path (:func:`~qpik.compiled.polish_kernels.polish_kernel` on the block's
    leading ``ws[DIMS]`` variables and ``ws[ROWS]`` rows, with daqp's multipliers); kept as
    it is when the polish does not succeed."""
    P, c, A, lob, hib, x, lam = qp_views(ws, index)
    nv, rows, full = int(ws[DIMS]), int(ws[ROWS]), x.shape[0]
    total = nv + rows
    x_out, y_out = np.empty(nv), np.empty(total)
    state, info = np.empty(total, dtype=np.int8), np.zeros(1, dtype=np.int64)
    code = polish_kernel(
        P[:nv, :nv], c[:nv], lob[:nv], hib[:nv], A[:rows, :nv], lob[full : full + rows],
        hib[full : full + rows], x[:nv], lam[:nv], lam[full : full + rows], 2 * total + 2,
        x_out, y_out, state, info,
    )  # fmt: skip
    if code == POLISHED:
        for i in range(nv):
            x[i] = x_out[i]


def _advance(A, b, kept, W, offsets, wflags, u_s, z, G, h, h_lo, lo, hi, params, ws):
    """:func:`advance_kernel`, the entry called from Python."""
    return advance_kernel(A, b, kept, W, offsets, wflags, u_s, z, G, h, h_lo, lo, hi, params, ws)


_M = "float64[:, ::1]"
_V = "float64[::1]"
_I = "int64[::1]"
ADVANCE_SIG = (
    f"int64({_M}, {_V}, {_M}, {_M}, {_I}, {_I}, {_V}, {_V}, {_M}, {_V}, {_V}, {_V}, {_V}, "
    f"{_V}, {_V})"
)
DAQP_SIG = ADVANCE_SIG[:-1] + ", int64[:, ::1])"


@functools.cache
def levels_advance() -> Any:
    """:func:`_advance` compiled (an entry called from Python); ``None`` if it does not
    compile here."""
    before = len(COMPILE_ERRORS)
    kernel = entry(ADVANCE_SIG)(_advance)
    if len(COMPILE_ERRORS) > before:
        del COMPILE_ERRORS[before:]
        return None
    return kernel


@functools.cache
def levels_daqp() -> Any:
    """:func:`_levels_daqp` compiled when daqp's C routines are bound; else ``None``."""
    if not daqp_direct.direct_available():
        return None
    before = len(COMPILE_ERRORS)
    kernel = entry(DAQP_SIG)(_levels_daqp)
    if len(COMPILE_ERRORS) > before:
        del COMPILE_ERRORS[before:]
        return None
    return kernel
