"""daqp's C layout mirrored with ``ctypes``, and daqp's library bound for the kernels.

The direct path of :mod:`qpik.compiled.daqp_direct` binds daqp's C structs, so it is enabled
only for the daqp releases whose headers are mirrored here (:data:`DAQP_SUPPORTED`, from their
``csrc/include``): :func:`daqp_library` checks the installed release, loads daqp's extension
module with ``ctypes`` and registers ``daqp_update_ldp`` and ``daqp_solve`` with LLVM under
private names (``llvmlite.binding.add_symbol``; nothing is loaded globally), which the kernels
call through :data:`c_update_ldp` and :data:`c_solve`. Any other release issues
:class:`~qpik.errors.SlowPathWarning` once (:func:`warn_slow_path`) and ``daqp.Model`` is used.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.metadata
import re
import warnings
from typing import Any

from ..errors import SlowPathWarning
from .jit import HAVE_NUMBA

DAQP_SUPPORTED = ("0.11.0", "0.11.1")
"""The daqp releases whose C structs are mirrored here (from their ``csrc/include``):
from the first (included) to the second (excluded), by release number (``0.11.0.post1`` is
0.11.0). ``pyproject.toml`` allows the 0.11 series; outside this range the direct path is off
and :class:`~qpik.errors.SlowPathWarning` says so once."""

#: the route daqp's solves take when the direct binding is off
SLOW_PATH = "daqp.Model, daqp's Python wrapper (a few µs more per QP solve)"


class DaqpProblem(ctypes.Structure):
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


class DaqpSettings(ctypes.Structure):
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


class DaqpWorkspace(ctypes.Structure):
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
        ("settings", ctypes.POINTER(DaqpSettings)),
        ("bnb", _P),
        ("outer_iter", _I),
        *[(nm, _P) for nm in ("hierarchy", "avi", "eq", "timer", "Mu")],
        *[(nm, _P) for nm in ("rho_ls", "rho_us", "w_ls", "w_us")],
        ("state", _I),
    ]


class DaqpResult(ctypes.Structure):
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


UPDATE_RINV, UPDATE_M, UPDATE_V, UPDATE_D, UPDATE_SENSE = 1, 2, 4, 8, 16
#: what ``daqp.Model.update(H=, f=, bupper=, blower=)`` asks for after a first solve
DAQP_UPDATE_MASK = UPDATE_RINV | UPDATE_V | UPDATE_D | UPDATE_SENSE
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


#: ``daqp_update_ldp(mask, work, problem)``, a numba ``ExternalFunction`` called from the kernels
#: (``None`` without numba); it links once :func:`daqp_library` has registered the symbol
c_update_ldp: Any
#: ``daqp_solve(result, work)``, likewise
c_solve: Any
if HAVE_NUMBA:
    from numba import types as _nbt

    c_update_ldp = _nbt.ExternalFunction(
        "qpik_daqp_update_ldp", _nbt.int32(_nbt.int32, _nbt.intp, _nbt.intp)
    )
    c_solve = _nbt.ExternalFunction("qpik_daqp_solve", _nbt.void(_nbt.intp, _nbt.intp))
else:  # pragma: no cover - the direct path is never used without numba
    c_update_ldp = c_solve = None


def direct_available() -> bool:
    """Whether daqp's C routines can be bound here (its layout is mirrored, numba is there):
    what the direct kernels need, checked without compiling any of them."""
    return HAVE_NUMBA and daqp_library() is not None
