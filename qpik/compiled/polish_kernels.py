r"""The active-set polish of :mod:`qpik.solvers.refine`, written once (compiled and plain).

The method (the guess, the primal–dual corrections, the restarts, the certificate) is described
in :mod:`qpik.solvers.refine`; these are its kernels, in scalar loops over caller-owned or
once-allocated arrays, so that one source runs compiled (numba) and as plain Python
(:func:`plain_run`). :func:`qpik.solvers.polish` calls :func:`polish_kernel` (compiled when numba
is installed); the compiled osqp and proxqp adapters call :func:`box_polish_kernel` on their
buffers.

The tolerances, the working-set moves and the KKT solve the method is made of are in
:mod:`qpik.compiled.polish_pieces` (constraints numbered bounds first, then rows; ``state``
(n+p,) int8 the working set), and importable from here. The working sets met in an attempt
are kept as the rows of an int8 array (a set met twice is a cycle).
"""

from __future__ import annotations

import functools
import sys
import warnings
from types import SimpleNamespace
from typing import Any

import numpy as np

from . import linalg, polish_pieces
from .jit import HAVE_NUMBA, jit, plain_namespace
from .linalg import lstsq_min_norm, lu_solve
from .polish_pieces import (
    ATTEMPT_TOLS,
    DUAL_TOL,
    FEASIBILITY_TOL,
    FIXED,
    FREE,
    GUESS_TOL,
    LOWER,
    LSQ_RESIDUAL_TOL,
    UPPER,
    WORKING_SET_TOL,
    add_violated,
    constraint_values,
    drop_wrong_sign,
    eqp,
    excess,
    guess,
    kkt_solve,
    violation,
)

#: the public names, :mod:`~qpik.compiled.polish_pieces`' and the linear algebra's included
__all__ = [
    "ATTEMPT_TOLS",
    "CYCLES",
    "DEPENDENT",
    "DUAL_TOL",
    "FEASIBILITY_TOL",
    "FIXED",
    "FREE",
    "GUESS_TOL",
    "LOWER",
    "LSQ_RESIDUAL_TOL",
    "MESSAGES",
    "NO_KKT_POINT",
    "NO_SOLUTION",
    "OFF_CONSTRAINTS",
    "POLISHED",
    "UPPER",
    "WORKING_SET_TOL",
    "active_set_method",
    "add_violated",
    "constraint_values",
    "drop_wrong_sign",
    "eqp",
    "excess",
    "guess",
    "kkt_solve",
    "lstsq_min_norm",
    "lu_solve",
    "plain_run",
    "polish_kernel",
    "polish_runner",
    "violation",
]

# outcomes of polish_kernel (index into MESSAGES)
POLISHED, CYCLES, NO_SOLUTION, DEPENDENT, OFF_CONSTRAINTS, NO_KKT_POINT = 0, 1, 2, 3, 4, 5
MESSAGES = (
    "",
    "the active set cycles",
    "the KKT system has no solution",
    "a violated constraint is dependent",
    "the KKT point violates a working-set constraint",
    "no KKT point within {limit} solves",
)


# --------------------------------------------------------------------------- the method
@jit()
def active_set_method(P, c, G, lo, hi, state, limit, vec, mat, idx, seen, blocked, x_out, y_out):
    """Correct the working set ``state`` (n+p,) until the KKT point is found (module doc of
    :mod:`qpik.solvers.refine`); returns ``(outcome, KKT solves)``.

    On success ``x_out`` (n,) is the polished point and ``y_out`` (n+p,) its multipliers. A
    constraint whose addition makes the equality system inconsistent is put back and blocked.
    Scratch: ``vec`` (9, n+p), ``mat`` (4, n+p, n+p), ``idx`` int64 (n+p,), ``seen`` int8
    (≥ limit, n+p) (the working sets met), ``blocked`` int8 (n+p,).
    """
    n = x_out.shape[0]
    total = state.shape[0]
    sx, sy, tx, ty, val, vscale = vec[0, :n], vec[1], vec[2, :n], vec[3], vec[4], vec[5]
    r, w, s = vec[6], vec[7], vec[8]
    K, A, U, V = mat[0], mat[1], mat[2], mat[3]
    for i in range(total):
        blocked[i] = 0
    n_blocked, count, last, have = 0, 0, -1, False
    for it in range(1, limit + 1):
        for e in range(count):  # a working set met before: a cycle
            same = True
            for i in range(total):
                if seen[e, i] != state[i]:
                    same = False
                    break
            if same:
                return CYCLES, it - 1
        for i in range(total):
            seen[count, i] = state[i]
        count += 1
        if eqp(P, c, G, lo, hi, state, tx, ty, K, r, A, U, V, w, s, idx):
            for i in range(n):
                sx[i] = tx[i]
            for i in range(total):
                sy[i] = ty[i]
            have = True
        else:
            if last < 0 or not have:
                return NO_SOLUTION, it
            state[last] = FREE  # the last addition made the set inconsistent: block it
            blocked[last] = 1
            n_blocked += 1
            last = -1
            count -= 1
        constraint_values(G, sx, val, vscale)
        added = add_violated(val, vscale, lo, hi, state, blocked, n)
        if added >= 0:
            last = added
            continue
        last = -1
        if drop_wrong_sign(P, c, sx, sy, lo, hi, state):
            continue
        if n_blocked > 0 and violation(val, vscale, lo, hi, state, True) > FEASIBILITY_TOL:
            return DEPENDENT, it
        for i in range(n):
            x_out[i] = min(max(sx[i], lo[i]), hi[i])
        constraint_values(G, x_out, val, vscale)
        if violation(val, vscale, lo, hi, state, False) > WORKING_SET_TOL:
            return OFF_CONSTRAINTS, it  # the certificate: every constraint holds at x_out
        for i in range(total):
            y_out[i] = sy[i]
        return POLISHED, it
    return NO_KKT_POINT, limit


@jit()
def polish_kernel(
    P, c, lb, ub, G, h_lo, h_hi, x, y_box, y_rows, limit, x_out, y_out, state_out, info
):
    """The polish of :func:`qpik.solvers.polish`: an outcome code (:data:`POLISHED` or the
    first attempt's failure, :data:`MESSAGES`), ``info[0]`` the KKT solves of the attempt.

    ``P`` (n, n), ``c``, ``lb``, ``ub`` (n,), ``G`` (p, n), ``h_lo``, ``h_hi`` (p,) (±inf
    where a side is absent), ``x`` (n,) the solver's point, ``y_box`` (n,) and ``y_rows`` (p,)
    its multipliers (qpsolvers' signs; length 0 or not finite: not used), ``limit`` the
    largest number of KKT solves per attempt. Attempts: the guess within
    :data:`ATTEMPT_TOLS` of each bound (the first with the multipliers). Fills ``x_out`` (n,),
    ``y_out`` (n+p,) (bounds then rows) and ``state_out`` (n+p,) int8: the polished point, its
    multipliers and working set on success; else ``x``, zeros and the first attempt's last
    working set.
    """
    n, p = x.shape[0], G.shape[0]
    total = n + p
    lo, hi = np.empty(total), np.empty(total)
    for i in range(n):
        lo[i], hi[i] = lb[i], ub[i]
    for j in range(p):
        lo[n + j], hi[n + j] = h_lo[j], h_hi[j]
    vec = np.empty((9, total))
    mat = np.empty((4, total, total))
    idx = np.empty(total, dtype=np.int64)
    seen = np.empty((max(limit, 1), total), dtype=np.int8)
    blocked = np.empty(total, dtype=np.int8)
    state = np.empty(total, dtype=np.int8)
    val, vscale = vec[4], vec[5]
    first, first_it = -1, 0
    for attempt in range(len(ATTEMPT_TOLS)):
        tol = ATTEMPT_TOLS[attempt]
        constraint_values(G, x, val, vscale)
        duals = attempt == 0
        guess(val[:n], lb, ub, y_box if duals else y_box[:0], tol, state[:n])
        guess(val[n:], h_lo, h_hi, y_rows if duals else y_rows[:0], tol, state[n:])
        code, it = active_set_method(
            P, c, G, lo, hi, state, limit, vec, mat, idx, seen, blocked, x_out, y_out
        )
        if code == POLISHED:
            for i in range(total):
                state_out[i] = state[i]
            info[0] = it
            return POLISHED
        if first < 0:
            first, first_it = code, it
            for i in range(total):
                state_out[i] = state[i]
    for i in range(n):
        x_out[i] = x[i]
    for i in range(total):
        y_out[i] = 0.0
    info[0] = first_it
    return first


@functools.cache
def plain_run() -> SimpleNamespace:
    """This module's kernels as plain Python (the compiled run, uncompiled)."""
    return plain_namespace([sys.modules[__name__], polish_pieces, linalg])


@functools.cache
def polish_runner() -> Any:
    """:func:`polish_kernel` as it runs here: compiled if numba is installed and compiles it
    (tried once, on a one-variable QP, with the argument types :func:`qpik.solvers.polish`
    passes), else its plain run (with a ``RuntimeWarning`` if compiling failed)."""
    if HAVE_NUMBA:
        one, none = np.ones(1), np.zeros(0)
        out = (np.empty(1), np.empty(1), np.empty(1, dtype=np.int8), np.zeros(1, dtype=np.int64))
        try:
            P, G = np.ones((1, 1)), np.zeros((0, 1))
            polish_kernel(P, one, -one, one, G, none, none, one, none, none, 4, *out)
            return polish_kernel
        except Exception as exc:  # an untested numba/LLVM: the same source, uncompiled
            warnings.warn(
                f"the polish runs as plain Python: {type(exc).__name__}: {exc}",
                RuntimeWarning,
                stacklevel=2,
            )
    return plain_run().polish_kernel
