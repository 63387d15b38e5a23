"""daqp's C routines called from the kernels, on a workspace owned here.

``daqp.Model.update`` + ``solve`` cost ≈ 9 µs, of which daqp's C work is ≈ 1.5 µs; the rest is
the Cython wrapper's argument handling and result copies. :class:`DaqpDirect` holds a daqp
workspace whose ``DAQPProblem`` points at the hot path's buffers, and the fused kernel
(:data:`qp_daqp_kernel`) calls ``daqp_update_ldp`` and ``daqp_solve`` on it with the Model's
update mask and warm start (the working set carries over). That binds daqp's C structs, so it
is enabled only for the daqp releases whose headers are mirrored in
:mod:`qpik.compiled.daqp_binding` (:data:`DAQP_SUPPORTED`, from their ``csrc/include``; that
module loads daqp's library and registers the symbols), after a once-per-process bitwise
self-check against ``daqp.Model`` (:func:`direct_verified`). Any other release, or a failed
self-check, issues :class:`~qpik.errors.SlowPathWarning` once and uses ``daqp.Model``. The
binding's names (:func:`daqp_library`, :func:`direct_available`, :func:`warn_slow_path`, ...)
are importable from here too.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Mapping
from typing import Any

import numpy as np

from .daqp_binding import (
    DAQP_SUPPORTED,
    DAQP_UPDATE_MASK,
    SLOW_PATH,
    UPDATE_M,
    DaqpProblem,
    DaqpWorkspace,
    c_solve,
    c_update_ldp,
    daqp_library,
    daqp_version,
    direct_available,
    direct_supported,
    release,
    warn_slow_path,
)
from .jit import COMPILE_ERRORS, entry
from .step_kernels import (
    BUILD_SIG,
    OK,
    SOLVER_FAILED,
    qp_build,
    qp_finish,
    workspace_size_kernel,
    workspace_solution,
    workspace_views,
)

#: the public names, the binding's included (and ``qp_daqp_kernel``, compiled on first read)
__all__ = [
    "DAQP_SIG",
    "DAQP_SUPPORTED",
    "DAQP_UPDATE_MASK",
    "SLOW_PATH",
    "DaqpDirect",
    "daqp_library",
    "daqp_version",
    "direct_available",
    "direct_supported",
    "direct_verified",
    "release",
    "warn_slow_path",
]

DAQP_SIG = BUILD_SIG[:-1] + ", int64[::1])"


def _qp_daqp_kernel(q, v_prev, u, z, a_prev, damping, gain, ws, out, handles):
    """The whole step with daqp: :func:`qp_build_kernel`, then ``daqp_update_ldp`` and
    ``daqp_solve`` on the workspace of :class:`DaqpDirect` (whose problem points at ``P, c,
    lo, hi`` of ``ws`` and whose solution is ``xs``), then :func:`qp_finish_kernel`.

    ``handles`` (16,) int64: ``[workspace, problem, result, update mask]`` addresses, then the
    ``DAQPResult`` struct (64 bytes; its exit flag is the int32 at byte 32 of it).
    """
    code = qp_build(q, v_prev, u, z, a_prev, damping, gain, ws, out)
    if code != OK:
        return code
    if c_update_ldp(np.int32(handles[3]), handles[0], handles[1]) < 0:
        return SOLVER_FAILED
    c_solve(handles[2], handles[0])
    if handles.view(np.int32)[2 * 8 + 8] < 1:
        return SOLVER_FAILED
    return qp_finish(workspace_solution(ws), True, out, int(ws[0]))


def _compile_daqp_kernel() -> Any:
    """:func:`_qp_daqp_kernel` compiled, only when daqp's C layout is known (its symbols must
    exist to link it); ``None`` otherwise or if it does not compile (then daqp.Model is used)."""
    if daqp_library() is None:
        return None
    before = len(COMPILE_ERRORS)
    kernel = entry(DAQP_SIG)(_qp_daqp_kernel)
    if len(COMPILE_ERRORS) > before:  # not fatal: the hot path uses daqp.Model instead
        del COMPILE_ERRORS[before:]
        return None
    return kernel


def __getattr__(name: str) -> Any:
    """``qp_daqp_kernel``: :func:`_qp_daqp_kernel` compiled on first reference (the u-form
    step with daqp; ``None`` where it does not compile), so that importing this module or
    running another step compiles nothing of it."""
    if name != "qp_daqp_kernel":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    kernel = globals()["qp_daqp_kernel"] = _compile_daqp_kernel()
    return kernel


class DaqpDirect:
    """A daqp workspace driven from the kernels (module doc, step 2).

    The ``DAQPProblem`` points at ``P, c, hi, lo`` of the hot path's persistent buffer and the
    ``DAQPResult`` at its ``xs``, so a step copies nothing. ``settings`` are daqp's (those of
    ``daqp.Model.settings``), applied before the setup as ``daqp.Model`` does. Updates use
    :data:`DAQP_UPDATE_MASK` with the problem's ``sense`` pointing at the workspace's own, which
    is what ``daqp.Model.update`` does after a solve (the working set carries over).

    Parameters
    ----------
    ws : array
        The hot path's persistent buffer (:func:`workspace_views`); it must outlive this object.
    settings : dict
        daqp settings by name (:data:`SETTINGS_NAMES`).
    """

    #: the settings this binding may write (no soft-constraint weights: they need a refresh)
    SETTINGS_NAMES = (
        "primal_tol",
        "dual_tol",
        "zero_tol",
        "pivot_tol",
        "progress_tol",
        "cycle_tol",
        "iter_limit",
        "fval_bound",
        "eps_prox",
        "eta_prox",
        "sing_tol",
        "refactor_tol",
        "time_limit",
    )

    def __init__(
        self,
        settings: dict[str, Any],
        P: np.ndarray,
        c: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        x: np.ndarray,
        lam: np.ndarray,
        A: np.ndarray | None = None,
    ) -> None:
        lib = daqp_library()
        if lib is None:
            raise RuntimeError("daqp's C layout is not one qpik mirrors")
        unknown = set(settings) - set(self.SETTINGS_NAMES)
        if unknown:
            raise ValueError(f"daqp settings not supported by the direct path: {sorted(unknown)}")
        n = P.shape[0]
        rows = 0 if A is None else A.shape[0]
        m = n + rows
        if c.shape != (n,) or lo.shape != (m,) or hi.shape != (m,) or x.shape != (n,):
            raise ValueError("daqp buffers: P (n, n), c (n,), lo and hi (n + rows,), x (n,)")
        if lam.shape != (m,) or (A is not None and A.shape != (rows, n)):
            raise ValueError("daqp buffers: lam (n + rows,), A (rows, n)")
        self._lib = lib
        self._buffers = (P, c, lo, hi, x, lam, A)  # kept alive: the C structs point at them
        self.settings = dict(settings)
        self.n, self.rows = n, rows
        self._sense = np.zeros(m, dtype=np.intc)
        a_ptr = None if A is None else A.ctypes.data
        self._problem = DaqpProblem(
            n, m, n, P.ctypes.data, c.ctypes.data, a_ptr, hi.ctypes.data, lo.ctypes.data
        )
        self._problem.sense = self._sense.ctypes.data
        self._work = DaqpWorkspace()
        self._setup_time = ctypes.c_double()
        # [workspace, problem, result, mask, pad x4, DAQPResult (8 words)]
        self.handles = np.zeros(16, dtype=np.int64)
        self.handles[0] = ctypes.addressof(self._work)
        self.handles[1] = ctypes.addressof(self._problem)
        self.handles[2] = self.handles.ctypes.data + 8 * 8
        self.handles[3] = DAQP_UPDATE_MASK | (UPDATE_M if rows else 0)
        self.handles[8] = x.ctypes.data  # DAQPResult.x
        self.handles[9] = lam.ctypes.data  # DAQPResult.lam
        self._live = False
        self.reset()

    @classmethod
    def on_workspace(cls, ws: np.ndarray, settings: dict[str, Any]) -> DaqpDirect:
        """The box QP ``P, c, lo, hi`` of the hot path's persistent buffer ``ws``
        (:func:`~qpik.compiled.step_kernels.workspace_views`), solution into its ``xs``."""
        _, _, _, _, P, c, lo, hi, _ = workspace_views(ws)
        n = int(ws[0])
        end = workspace_size_kernel(n)
        return cls(settings, P, c, lo, hi, ws[end - 2 * n : end - n], ws[end - n : end], None)

    def reset(self) -> None:
        """Free the workspace and set it up again (a cold start, like a new ``daqp.Model``)."""
        self.close()
        lib, work = self._lib, ctypes.byref(self._work)
        ctypes.memset(work, 0, ctypes.sizeof(self._work))
        lib.allocate_daqp_settings(work)
        s = self._work.settings.contents
        for name, value in self.settings.items():
            setattr(s, name, value)
        P, c, lo, hi, _x, _lam, A = self._buffers
        P[...] = np.eye(self.n)  # any well-posed problem: every step overwrites it
        c[...] = 0.0
        lo[...], hi[...] = -1.0, 1.0
        if A is not None:
            A[...] = 0.0
        self._problem.sense = self._sense.ctypes.data
        flag = lib.setup_daqp_main(
            ctypes.byref(self._problem), work, ctypes.byref(self._setup_time), 0
        )
        if flag < 0:  # pragma: no cover - an identity QP with a box cannot fail
            raise RuntimeError(f"daqp setup failed with exit flag {flag}")
        self._problem.sense = self._work.sense
        self._live = True

    def close(self) -> None:
        """Free daqp's allocations (idempotent)."""
        if getattr(self, "_live", False):
            self._lib.free_daqp_workspace(ctypes.byref(self._work))
            self._lib.free_daqp_ldp(ctypes.byref(self._work))
            self._live = False

    def __del__(self) -> None:
        self.close()


def direct_verified(settings: Mapping[str, Any]) -> bool:
    """Whether :class:`DaqpDirect` reproduces ``daqp.Model`` on a few box QPs, bound-active ones
    included, bitwise, with daqp's ``settings`` (the controllers pass theirs,
    ``qpik.solvers.ACCURATE_OPTIONS["daqp"]``); checked once per process and settings."""
    return _verified(tuple(sorted(settings.items())))


@functools.cache
def _verified(items: tuple[tuple[str, Any], ...]) -> bool:
    if not direct_available():
        return False
    import daqp

    rng = np.random.default_rng(0)
    n = 5
    ws = np.zeros(workspace_size_kernel.py_func(n))
    ws[0] = n
    settings = dict(items)
    direct = DaqpDirect.on_workspace(ws, settings)
    _, _, _, _, P, c, lo, hi, _ = workspace_views.py_func(ws)
    xs = workspace_solution.py_func(ws)
    lib = daqp_library()
    model = None
    for _ in range(4):
        a = rng.normal(size=(3, n))
        Pk = a.T @ a + 0.1 * np.eye(n)
        ck = rng.normal(size=n)
        lok, hik = -np.abs(rng.normal(size=n)) * 0.3, np.abs(rng.normal(size=n)) * 0.3
        P[...], c[...], lo[...], hi[...] = Pk, ck, lok, hik
        h = direct.handles
        if lib.daqp_update_ldp(int(h[3]), int(h[0]), int(h[1])) < 0:
            warn_slow_path(
                f"the direct daqp binding failed its self-check on daqp {daqp_version()}"
            )
            return False
        lib.daqp_solve(int(h[2]), int(h[0]))
        flag = int(h.view(np.int32)[24])
        if model is None:
            model = daqp.Model()
            model.setup(Pk, ck, np.zeros((0, n)), hik, lok)
            s = model.settings
            s.update(settings)
            model.settings = s
        else:
            model.update(H=Pk, f=ck, bupper=hik, blower=lok)
        x_ref, _f, flag_ref, _i = model.solve()
        if flag != flag_ref or not np.allclose(xs, x_ref, rtol=0.0, atol=1e-12):
            warn_slow_path(
                f"the direct daqp binding disagrees with daqp.Model on daqp {daqp_version()}"
            )
            return False
    direct.close()
    return True
