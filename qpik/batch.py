r"""Kinematics and closed-form DLS steps of many arms at once (one chain, ``N`` states).

For each row ``i`` of ``Q`` (N, n), with the chain's position ``x(q)`` and Jacobian ``J(q)``:

.. math::

    V_i = J_\lambda U_i + (I - J_\lambda J) Z_i
        = Z_i + J^T (J J^T + \lambda^2 I)^{-1} (U_i - J Z_i), \qquad J = J(Q_i),

the reference step of docs/design.md §3, vectorised. Two backends compute it from one source, the
kernels of :mod:`qpik.compiled.dh_kernels`:

* ``"numba"`` (needs the ``qpik[fast]`` extra): the compiled per-arm kernels in a ``prange``
  loop over the arms, on all cores;
* ``"numpy"``: the same kernels run as plain Python on arrays with a trailing batch axis, so
  every scalar operation becomes one numpy operation over the ``N`` arms (forward pass, cross
  products and the closed-form ``L D Lᵀ`` solve of the 3x3 systems).

:func:`batch_pose_dls_step` is the same step for the 6-row pose task (``U`` (N, 6), ``J`` the
world-frame ``[J_v; J_ω]``), its kernel written once in :mod:`qpik.compiled.batch_kernels`.

``backend="auto"`` picks ``"numba"`` when it is installed.
"""

from __future__ import annotations

import numpy as np

from ._validation import check_matrix, check_scalar
from .compiled import batch_kernels, dh_kernels
from .compiled.chain_arrays import DHArrays
from .errors import InvalidInputError, MissingDependencyError
from .robots.chain import DHChain

BACKENDS = ("numpy", "numba")


def available_backends() -> tuple[str, ...]:
    """The backends usable here: ``("numpy", "numba")``, or ``("numpy",)`` without numba."""
    return BACKENDS if dh_kernels.HAVE_NUMBA else ("numpy",)


def _resolve(backend: str) -> str:
    if backend == "auto":
        return "numba" if dh_kernels.HAVE_NUMBA else "numpy"
    if backend not in BACKENDS:
        raise InvalidInputError(f"backend must be one of {['auto', *BACKENDS]}, got {backend!r}")
    if backend not in available_backends():
        raise MissingDependencyError(
            f"backend={backend!r} needs numba, which is not installed: pip install 'qpik[fast]' "
            f"(available: {list(available_backends())})"
        )
    return backend


# ----------------------------------------------------------------------------- numpy backend
def _numpy_frames(dh: DHArrays, Q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Batch-last forward pass: ``x`` (3, N), ``J`` (3, n, N), joint axes (n, 3, N)."""
    plain = dh_kernels.plain_kernels()
    n, N = Q.shape[1], Q.shape[0]
    axes, points = np.empty((n, 3, N)), np.empty((n, 3, N))
    x, J, R = np.empty((3, N)), np.empty((3, n, N)), np.empty((3, 3, N))
    plain.chain_frames(np.ascontiguousarray(Q.T), *dh.args, axes, points, x, R)
    plain.jacobian(axes, points, x, J)
    return x, J, axes


def _numpy_kinematics(dh: DHArrays, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, J, _ = _numpy_frames(dh, Q)
    return np.ascontiguousarray(x.T), np.ascontiguousarray(np.moveaxis(J, 2, 0))


def _numpy_dls(
    dh: DHArrays, Q: np.ndarray, U: np.ndarray, damping: float, Z: np.ndarray | None
) -> np.ndarray:
    _, J, _ = _numpy_frames(dh, Q)
    z = np.zeros((dh.n, 1)) if Z is None else np.ascontiguousarray(Z.T)
    V = np.empty((dh.n, Q.shape[0]))
    dh_kernels.plain_kernels().dls_kernel(J, np.ascontiguousarray(U.T), damping, z, V)
    return np.ascontiguousarray(V.T)


# ----------------------------------------------------------------------------- numba backend
def _numba_buffers(N: int, n: int) -> tuple[np.ndarray, ...]:
    """``X`` (N, 3), ``J`` (N, 3, n), the joint axes and points workspaces (N, n, 3) and the
    tool orientations (N, 3, 3): one per arm (kinematics) or per chunk of arms (DLS step)."""
    X, J = np.empty((N, 3)), np.empty((N, 3, n))
    return X, J, np.empty((N, n, 3)), np.empty((N, n, 3)), np.empty((N, 3, 3))


def _numba_kinematics(dh: DHArrays, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    X, J, axes, points, R = _numba_buffers(*Q.shape)
    batch_kernels.batch_kinematics_kernel(np.ascontiguousarray(Q), *dh.args, X, J, axes, points, R)
    return X, J


def _numba_dls(
    dh: DHArrays, Q: np.ndarray, U: np.ndarray, damping: float, Z: np.ndarray | None
) -> np.ndarray:
    N, n = Q.shape
    Z = np.zeros((N, n)) if Z is None else np.ascontiguousarray(Z)
    V = np.empty((N, n))
    batch_kernels.batch_dls_kernel(
        np.ascontiguousarray(Q),
        *dh.args,
        np.ascontiguousarray(U),
        damping,
        Z,
        V,
        *_numba_buffers(batch_kernels.chunk_count(N), n),  # one workspace per chunk of arms
    )
    return V


def _numba_pose_dls(
    dh: DHArrays, Q: np.ndarray, U: np.ndarray, damping: float, Z: np.ndarray | None
) -> np.ndarray:
    N, n = Q.shape
    Z = np.zeros((N, n)) if Z is None else np.ascontiguousarray(Z)
    V = np.empty((N, n))
    C = batch_kernels.chunk_count(N)  # one workspace per chunk of arms
    buffers = (np.empty((C, 3)), np.empty((C, 3, 3)), np.empty((C, 6, n)))
    workspaces = (np.empty((C, n, 3)), np.empty((C, n, 3)), np.empty((C, 6, 6)), np.empty((C, 6)))
    batch_kernels.batch_pose_dls_kernel(
        np.ascontiguousarray(Q), *dh.args, np.ascontiguousarray(U), damping, Z, V, *buffers,
        *workspaces,
    )  # fmt: skip
    return V


def _numpy_pose_dls(
    dh: DHArrays, Q: np.ndarray, U: np.ndarray, damping: float, Z: np.ndarray | None
) -> np.ndarray:
    N, n = Q.shape
    z = np.zeros((n, N)) if Z is None else np.ascontiguousarray(Z.T)
    V = np.empty((n, N))
    buffers = (np.empty((3, N)), np.empty((3, 3, N)), np.empty((6, n, N)))
    workspaces = (np.empty((n, 3, N)), np.empty((n, 3, N)), np.empty((6, 6, N)), np.empty((6, N)))
    batch_kernels.plain_batch_kernels().pose_dls(
        np.ascontiguousarray(Q.T), *dh.args, np.ascontiguousarray(U.T), damping, z, V, *buffers,
        *workspaces,
    )  # fmt: skip
    return np.ascontiguousarray(V.T)


_KINEMATICS = {"numpy": _numpy_kinematics, "numba": _numba_kinematics}
_DLS = {"numpy": _numpy_dls, "numba": _numba_dls}
_POSE_DLS = {"numpy": _numpy_pose_dls, "numba": _numba_pose_dls}


# ----------------------------------------------------------------------------- public API
def batch_kinematics(
    chain: DHChain, Q: object, *, backend: str = "auto"
) -> tuple[np.ndarray, np.ndarray]:
    """End-effector positions and position Jacobians of ``N`` configurations of ``chain``.

    Parameters
    ----------
    chain : DHChain
    Q : (N, n) array
        Joint configurations [rad], one per row.
    backend : {"auto", "numpy", "numba"}

    Returns
    -------
    X : (N, 3) array
        ``X[i] = x(Q[i])`` [m].
    J : (N, 3, n) array
        ``J[i] = J(Q[i])`` [m/rad].

    Raises
    ------
    InvalidInputError
        On a wrong shape, a non-finite entry or an unknown backend.
    MissingDependencyError
        For ``backend="numba"`` without numba (the ``qpik[fast]`` extra).
    """
    Q = check_matrix("Q", Q, (None, chain.n))
    return _KINEMATICS[_resolve(backend)](DHArrays.from_chain(chain), Q)


def batch_dls_step(
    chain: DHChain,
    Q: object,
    U: object,
    damping: float,
    Z: object | None = None,
    *,
    backend: str = "auto",
) -> np.ndarray:
    r"""Closed-form DLS step (module docstring) for ``N`` arms at once.

    Parameters
    ----------
    chain : DHChain
    Q : (N, n) array
        Joint configurations [rad].
    U : (N, 3) array
        Task-space velocity commands [m/s].
    damping : float
        λ [m], ``> 0``.
    Z : (N, n) array, optional
        Secondary joint velocities [rad/s] (default 0).
    backend : {"auto", "numpy", "numba"}

    Returns
    -------
    V : (N, n) array
        Joint velocities [rad/s].

    Raises
    ------
    InvalidInputError
        On a wrong shape, a non-finite entry, ``damping <= 0`` or an unknown backend.
    MissingDependencyError
        For ``backend="numba"`` without numba (the ``qpik[fast]`` extra).
    """
    return _DLS[_resolve(backend)](*_checked(chain, Q, U, damping, Z, 3))


def batch_pose_dls_step(
    chain: DHChain,
    Q: object,
    U: object,
    damping: float,
    Z: object | None = None,
    *,
    backend: str = "auto",
) -> np.ndarray:
    r"""Closed-form DLS step of the 6-row pose task for ``N`` arms at once.

    .. math::

        V_i = Z_i + J^T (J J^T + \lambda^2 I_6)^{-1} (U_i - J Z_i), \qquad
        J = \begin{bmatrix} J_v(Q_i) \\ J_\omega(Q_i) \end{bmatrix},

    :func:`qpik.dls.dls_step` on the world-frame pose Jacobian (``J_v`` the position Jacobian at
    the tool point, ``J_ω`` the joint axes: :meth:`DHChain.pose_jacobian`), docs/design.md §3–4.
    The 6x6 system is solved by Cholesky (:func:`qpik.compiled.batch_kernels.dls_rows_kernel`).

    Parameters
    ----------
    chain : DHChain
    Q : (N, n) array
        Joint configurations [rad].
    U : (N, 6) array
        Twist commands ``[v; ω]`` [m/s; rad/s], world frame.
    damping : float
        λ [m], ``> 0`` (one λ for the linear and the angular rows, as in ``dls_step``).
    Z : (N, n) array, optional
        Secondary joint velocities [rad/s] (default 0).
    backend : {"auto", "numpy", "numba"}

    Returns
    -------
    V : (N, n) array
        Joint velocities [rad/s].

    Raises
    ------
    InvalidInputError
        On a wrong shape, a non-finite entry, ``damping <= 0`` or an unknown backend.
    MissingDependencyError
        For ``backend="numba"`` without numba (the ``qpik[fast]`` extra).
    """
    return _POSE_DLS[_resolve(backend)](*_checked(chain, Q, U, damping, Z, 6))


def _checked(
    chain: DHChain, Q: object, U: object, damping: object, Z: object, m: int
) -> tuple[DHArrays, np.ndarray, np.ndarray, float, np.ndarray | None]:
    """The batched closed forms' arguments checked (``U`` of ``m`` columns), and the chain's
    packed arrays."""
    Q = check_matrix("Q", Q, (None, chain.n))
    U = check_matrix("U", U, (Q.shape[0], m))
    damping = check_scalar("damping", damping, low=0.0, low_open=True)
    if Z is not None:
        Z = check_matrix("Z", Z, Q.shape)
    return DHArrays.from_chain(chain), Q, U, damping, Z
