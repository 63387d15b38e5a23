"""daqp's C routines called from the kernels, on a workspace owned here.

``daqp.Model.update`` + ``solve`` cost ≈ 9 µs, of which daqp's C work is ≈ 1.5 µs; the rest is
the Cython wrapper's argument handling and result copies. :class:`DaqpDirect` holds a daqp
workspace whose ``DAQPProblem`` points at the hot path's buffers, and the fused kernel
(:data:`qp_daqp_kernel`) calls ``daqp_update_ldp`` and ``daqp_solve`` on it with the Model's
update mask and warm start (the working set carries over). That binds daqp's C structs, so it
is enabled only for the daqp releases whose headers are mirrored here
(:data:`DAQP_SUPPORTED`, from their ``csrc/include``), after a once-per-process bitwise
self-check against ``daqp.Model`` (:func:`direct_verified`). Any other release, or a failed
self-check, issues :class:`~qpik.errors.SlowPathWarning` once and uses ``daqp.Model``. The
symbols are registered with LLVM under private names (``llvmlite.binding.add_symbol``); nothing
is loaded globally.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.metadata
import re
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import SlowPathWarning
from .jit import COMPILE_ERRORS, HAVE_NUMBA, entry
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

DAQP_SUPPORTED = ("0.11.0", "0.11.1")
"""The daqp releases whose C structs :class:`DaqpDirect` mirrors (from their ``csrc/include``):
from the first (included) to the second (excluded), by release number (``0.11.0.post1`` is
0.11.0). ``pyproject.toml`` allows the 0.11 series; outside this range the direct path is off
and :class:`~qpik.errors.SlowPathWarning` says so once."""

#: the route daqp's solves take when the direct binding is off
SLOW_PATH = "daqp.Model, daqp's Python wrapper (a few µs more per QP solve)"

DAQP_SIG = BUILD_SIG[:-1] + ", int64[::1])"


class _Problem(ctypes.Structure):
    """``DAQPProblem`` (``csrc/include/types.h`` of daqp 0.11)."""

    _fields_ = [
        ("n", ctypes.c_int),
        ("m", ctypes.c_int),
        ("ms", ctypes.c_int),
        ("H", ctypes.c_void_p),
        ("f", ctypes.c_void_p),
        ("A", ctypes.c_void_p),
        ("bupper", ctypes.c_void_p),
        ("blower", ctypes.c_void_p),
        ("sense", ctypes.c_void_p),
        ("break_points", ctypes.c_void_p),
        ("nh", ctypes.c_int),
        ("problem_type", ctypes.c_int),
    ]


class _Settings(ctypes.Structure):
    """``DAQPSettings`` (daqp 0.11); the names are those of ``daqp.Model.settings``."""

    _fields_ = [
        ("primal_tol", ctypes.c_double),
        ("dual_tol", ctypes.c_double),
        ("zero_tol", ctypes.c_double),
        ("pivot_tol", ctypes.c_double),
        ("progress_tol", ctypes.c_double),
        ("cycle_tol", ctypes.c_int),
        ("iter_limit", ctypes.c_int),
        ("fval_bound", ctypes.c_double),
        ("eps_prox", ctypes.c_double),
        ("eta_prox", ctypes.c_double),
        ("rho_soft", ctypes.c_double),
        ("rel_subopt", ctypes.c_double),
        ("abs_subopt", ctypes.c_double),
        ("sing_tol", ctypes.c_double),
        ("refactor_tol", ctypes.c_double),
        ("time_limit", ctypes.c_double),
        ("w_soft", ctypes.c_double),
        ("eq_reduction", ctypes.c_int),
        ("presolve", ctypes.c_int),
    ]


_P = ctypes.c_void_p
_I = ctypes.c_int


class _Workspace(ctypes.Structure):
    """``DAQPWorkspace`` (daqp 0.11), opaque here but for ``sense`` and ``settings``."""

    _fields_ = [
        *[(nm, _P) for nm in ("qp",)],
        *[(nm, _I) for nm in ("n", "m", "ms")],
        *[(nm, _P) for nm in ("M", "dupper", "dlower", "Rinv", "v", "sense", "scaling")],
        *[(nm, _P) for nm in ("RinvD", "x", "xold", "lam", "lam_star", "u")],
        ("fval", ctypes.c_double),
        *[(nm, _P) for nm in ("L", "D", "xldl", "zldl")],
        ("reuse_ind", _I),
        ("WS", _P),
        *[(nm, _I) for nm in ("n_active", "iterations", "sing_ind")],
        ("prox_mask", _P),
        ("n_prox", _I),
        ("soft_slack", ctypes.c_double),
        ("settings", ctypes.POINTER(_Settings)),
        ("bnb", _P),
        ("outer_iter", _I),
        *[(nm, _P) for nm in ("hierarchy", "avi", "eq", "timer", "Mu")],
        *[(nm, _P) for nm in ("rho_ls", "rho_us", "w_ls", "w_us")],
        ("state", _I),
    ]


class _Result(ctypes.Structure):
    """``DAQPResult`` (daqp 0.11, ``api.h``)."""

    _fields_ = [
        ("x", _P),
        ("lam", _P),
        ("fval", ctypes.c_double),
        ("soft_slack", ctypes.c_double),
        ("exitflag", _I),
        ("iter", _I),
        ("nodes", _I),
        ("solve_time", ctypes.c_double),
        ("setup_time", ctypes.c_double),
    ]


_UPDATE_RINV, _UPDATE_M, _UPDATE_V, _UPDATE_D, _UPDATE_SENSE = 1, 2, 4, 8, 16
#: what ``daqp.Model.update(H=, f=, bupper=, blower=)`` asks for after a first solve
DAQP_UPDATE_MASK = _UPDATE_RINV | _UPDATE_V | _UPDATE_D | _UPDATE_SENSE
_DAQP_FUNCTIONS = (
    "allocate_daqp_settings",
    "setup_daqp_main",
    "daqp_update_ldp",
    "daqp_solve",
    "free_daqp_workspace",
    "free_daqp_ldp",
)


def daqp_version() -> str:
    """The installed daqp's version (its distribution metadata)."""
    return importlib.metadata.version("daqp")


def release(version: str) -> tuple[int, int, int]:
    """The release number of a version string, three parts: ``"0.11"`` -> ``(0, 11, 0)``,
    ``"0.11.0.post1"`` -> ``(0, 11, 0)``; ``(-1, -1, -1)`` when it does not start with one."""
    match = re.match(r"\d+(?:\.\d+)*", version.strip())
    if match is None:
        return (-1, -1, -1)
    parts = [int(x) for x in match.group().split(".")][:3]
    major, minor, micro = parts + [0] * (3 - len(parts))
    return (major, minor, micro)


def direct_supported(version: str) -> bool:
    """Whether daqp ``version`` lies in :data:`DAQP_SUPPORTED` (lowest included, highest not)."""
    low, high = (release(v) for v in DAQP_SUPPORTED)
    return low <= release(version) < high


@functools.cache
def warn_slow_path(reason: str) -> None:
    """Issue :class:`~qpik.errors.SlowPathWarning` once per ``reason`` per process, naming
    :data:`SLOW_PATH` (``warn_slow_path.cache_clear()`` re-arms it)."""
    warnings.warn(
        f"{reason}: the daqp QP solves take the slower path through {SLOW_PATH} instead of the "
        f"direct binding; install daqp=={DAQP_SUPPORTED[0]} for the direct path",
        SlowPathWarning,
        stacklevel=3,
    )


@functools.cache
def daqp_library() -> Any:
    """``ctypes`` handle on daqp's extension module if its C layout is the one mirrored here
    (:data:`DAQP_SUPPORTED`; outside it :func:`warn_slow_path`) and numba can call into it, else
    ``None``. Cached: ``daqp_library.cache_clear()`` checks again.

    The kernels call ``daqp_update_ldp`` and ``daqp_solve`` through the LLVM symbols
    ``qpik_daqp_update_ldp`` / ``qpik_daqp_solve``, registered here (nothing is made global).
    """
    if not HAVE_NUMBA:
        return None
    try:
        import daqp

        version = daqp_version()
    except (ImportError, importlib.metadata.PackageNotFoundError):
        return None
    if not direct_supported(version):
        warn_slow_path(
            f"daqp {version} is outside the releases whose C layout qpik's direct daqp binding "
            f"mirrors (>= {DAQP_SUPPORTED[0]}, < {DAQP_SUPPORTED[1]})"
        )
        return None
    try:
        lib = ctypes.CDLL(daqp.__file__)
        for name in _DAQP_FUNCTIONS:
            getattr(lib, name)
    except (OSError, AttributeError):
        return None
    import llvmlite.binding as llvm

    for name in ("daqp_update_ldp", "daqp_solve"):
        llvm.add_symbol(f"qpik_{name}", ctypes.cast(getattr(lib, name), ctypes.c_void_p).value)
    lib.allocate_daqp_settings.argtypes = [_P]
    lib.setup_daqp_main.argtypes = [_P, _P, _P, _I]
    lib.setup_daqp_main.restype = _I
    lib.daqp_update_ldp.argtypes = [_I, _P, _P]
    lib.daqp_update_ldp.restype = _I
    lib.daqp_solve.argtypes = [_P, _P]
    lib.free_daqp_workspace.argtypes = [_P]
    lib.free_daqp_ldp.argtypes = [_P]
    return lib


_c_update_ldp: Any  # numba ExternalFunctions (None without numba), called from kernels only
_c_solve: Any
if HAVE_NUMBA:
    from numba import types as _nbt

    _c_update_ldp = _nbt.ExternalFunction(
        "qpik_daqp_update_ldp", _nbt.int32(_nbt.int32, _nbt.intp, _nbt.intp)
    )
    _c_solve = _nbt.ExternalFunction("qpik_daqp_solve", _nbt.void(_nbt.intp, _nbt.intp))
else:  # pragma: no cover - the direct path is never used without numba
    _c_update_ldp = _c_solve = None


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
    if _c_update_ldp(np.int32(handles[3]), handles[0], handles[1]) < 0:
        return SOLVER_FAILED
    _c_solve(handles[2], handles[0])
    if handles.view(np.int32)[2 * 8 + 8] < 1:
        return SOLVER_FAILED
    return qp_finish(workspace_solution(ws), True, out, int(ws[0]))


def direct_available() -> bool:
    """Whether daqp's C routines can be bound here (its layout is mirrored, numba is there):
    what the direct kernels need, checked without compiling any of them."""
    return HAVE_NUMBA and daqp_library() is not None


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
        self._problem = _Problem(
            n, m, n, P.ctypes.data, c.ctypes.data, a_ptr, hi.ctypes.data, lo.ctypes.data
        )
        self._problem.sense = self._sense.ctypes.data
        self._work = _Workspace()
        self._setup_time = ctypes.c_double()
        # [workspace, problem, result, mask, pad x4, DAQPResult (8 words)]
        self.handles = np.zeros(16, dtype=np.int64)
        self.handles[0] = ctypes.addressof(self._work)
        self.handles[1] = ctypes.addressof(self._problem)
        self.handles[2] = self.handles.ctypes.data + 8 * 8
        self.handles[3] = DAQP_UPDATE_MASK | (_UPDATE_M if rows else 0)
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
