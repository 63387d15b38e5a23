r"""The task interface: what every task gives the QP builder.

A task is any object with a method ``compute(robot, q) -> TaskRows``. :class:`Task` is the
base class the built-in tasks derive from; a user's own task may derive from it or merely
provide ``compute`` (duck typing). The controller checks the rows (shapes, finite values, a
valid weight) before any solver state changes.

One task contributes the term

.. math::

    \tfrac12 \big\| W^{1/2} (J v - u - s\,u_s) \big\|^2

to its level's objective: ``J`` (m, n) its Jacobian rows, ``u`` (m,) its commanded velocity,
``W`` its weight, ``(m,)`` (diagonal) or ``(m, m)`` (symmetric positive semi-definite), and
``u_s`` (m,) an optional *scalable* feed-forward multiplied by the step's scale variable
``s ∈ [0, 1]`` (first level only; see :mod:`qpik.hierarchy`).

Null-space terms
----------------
A task whose class sets ``nullspace = True`` (the built-in :class:`~qpik.tasks.ManipulabilityTask`)
gives ``J = I`` and a joint velocity ``u = z``. It is not stacked as rows: its ``u`` is added to
the ``z`` of the damping term ``½λ²‖v − z‖²`` (one weighted level, the closed form's
``(I − J_λ J) z``) or of the final stage ``½‖v − z‖²`` (strict levels). See
:mod:`qpik.hierarchy`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from .._validation import (
    as_real_array,
    check_scalar,
    check_vector,
    frozen_copy,
    overwrite,
    short_repr,
)
from ..errors import InvalidInputError
from ..robots.chain import MAX_LENGTH

if TYPE_CHECKING:  # pragma: no cover
    from typing import Self

    from ..robots.protocol import Robot

_F64 = np.dtype(np.float64)
_CACHE_SIZE = 64  # distinct weights (or sizes) whose checks and roots are kept
_CACHED_WEIGHT = 1024  # largest number of entries of a weight whose check and root are kept
_add = np.add.reduce  # _add(x, None): the sum of every entry of x


@dataclass(frozen=True)
class TaskRows:
    """The rows one task adds to its level at one configuration.

    Attributes
    ----------
    jacobian : (m, n) array
        ``J``: task velocity per joint velocity.
    velocity : (m,) array
        ``u``: commanded task velocity (feed-forward plus feedback).
    weight : (m,) or (m, m) array
        ``W``: diagonal weights, or a symmetric positive semi-definite matrix.
    scalable : (m,) array, optional
        ``u_s``: feed-forward scaled by ``s ∈ [0, 1]`` (first level only).
    """

    jacobian: np.ndarray
    velocity: np.ndarray
    weight: np.ndarray
    scalable: np.ndarray | None = None


class CheckedRows(TaskRows):
    """Rows a built-in task guarantees: float64 arrays of matching shapes with finite values,
    computed from a robot's ``tip_kinematics`` (:mod:`qpik.robots.tip`) and the task's own
    read-only constants. :func:`check_rows` checks only their width and their weight."""


class Task(ABC):
    """Base class of the tasks: ``compute(robot, q)`` gives the task's :class:`TaskRows`."""

    #: the task's ``u`` is a joint velocity ``z`` for the damping term (module doc)
    nullspace: ClassVar[bool] = False

    @abstractmethod
    def compute(self, robot: Robot, q: np.ndarray) -> TaskRows:
        """The task's rows at configuration ``q`` (n,) [rad] of ``robot``."""


def check_gain(name: str, gain: object) -> float:
    """A feedback gain ``K >= 0`` [1/s]."""
    return check_scalar(name, gain, low=0.0)


def check_weight(name: str, weight: object, m: int | None) -> np.ndarray:
    """A task weight: a scalar (broadcast to ``(m,)``), ``(m,)`` entries ``>= 0``, or an
    ``(m, m)`` symmetric positive semi-definite matrix. ``m`` None: any size (a scalar then
    stays a ``(1,)`` array, broadcast later)."""
    arr = as_real_array(name, weight, "a number or a numeric array")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite, got {short_repr(arr)}")
    if arr.ndim == 0:
        arr = np.full(1 if m is None else m, float(arr))
    if arr.ndim == 1:
        if m is not None and arr.shape[0] != m:
            raise InvalidInputError(
                f"{name} must be a scalar or have shape ({m},), got {arr.shape}"
            )
        if np.any(arr < 0.0):
            raise InvalidInputError(f"{name} must be >= 0, got {short_repr(arr)}")
        return arr
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or (m is not None and arr.shape[0] != m):
        want = "(m, m)" if m is None else f"({m}, {m})"
        raise InvalidInputError(f"{name} must be a scalar, a vector or {want}, got {arr.shape}")
    sym_tol = 1e-12 * max(1.0, float(np.abs(arr).max()))
    if not np.allclose(arr, arr.T, rtol=0.0, atol=sym_tol):
        raise InvalidInputError(f"{name} must be symmetric, got\n{arr}")
    if float(np.linalg.eigvalsh(arr).min()) < -sym_tol:
        raise InvalidInputError(f"{name} must be positive semi-definite, got\n{arr}")
    return arr


def check_point(name: str, x: object) -> np.ndarray:
    """A point (3,) [m]: finite real numbers within :data:`~qpik.robots.chain.MAX_LENGTH` (100 m)
    per axis, the physical bound of the robots' lengths."""
    p = check_vector(name, x, 3)
    if not np.abs(p).max() <= MAX_LENGTH:
        raise InvalidInputError(
            f"{name} must be within {MAX_LENGTH:g} m on each axis, got {short_repr(p)} m"
        )
    return p


def check_optional_vector(name: str, x: object, size: int) -> np.ndarray | None:
    """``None`` or a finite ``(size,)`` vector."""
    return None if x is None else check_vector(name, x, size)


def constant(x: np.ndarray | None) -> np.ndarray | None:
    """The task's read-only copy of a checked parameter (``None`` stays ``None``;
    :func:`~qpik._validation.frozen_copy`): the task's setters write new values into it in
    place (:func:`~qpik._validation.overwrite`)."""
    return None if x is None else frozen_copy(x)


class Targeted:
    """``with_target``: a task's value-semantics twin of its ``set_target`` (a new task)."""

    def with_target(self, target: object) -> Self:
        """A new task equal to this one but for ``target`` (checked as by the constructor);
        this task is unchanged. A loop that moves the target every cycle calls ``set_target``
        on one task instead (no new task, no allocation)."""
        task: Any = self  # a dataclass (every task is one): dataclasses.replace takes it
        return dataclasses.replace(task, target=target)


@dataclass(frozen=True, eq=False)
class CompiledSpec:
    """What the compiled step needs of a built-in task (:mod:`qpik.compiled.tasks_kernels`).

    Attributes
    ----------
    kind : int
        :data:`~qpik.compiled.tasks_kernels.KIND_POSE`, ``KIND_POSITION``, ...
    rows : int
        The task's rows (0: a null-space term).
    constants : (k,) array
        ``[K, W^{1/2}]``, the weight's root diagonal (rows,) or row-major (rows, rows).
    full_weight : bool
        Whether the root is a full matrix.
    live : (l,) array, optional
        The task's own array of the values its setters change (target, feed-forward, scalable
        part and their flags), kept in step with its fields: the step reads it every cycle.
    """

    kind: int
    rows: int
    constants: np.ndarray
    full_weight: bool
    live: np.ndarray | None = None


def weight_spec(
    kind: int, gain: float, weight: np.ndarray, live: np.ndarray | None
) -> CompiledSpec:
    """The :class:`CompiledSpec` of a task of ``kind`` with gain ``K`` and ``weight`` (``(m,)``
    or ``(m, m)``, checked)."""
    root = weight_sqrt(weight)
    constants = np.concatenate([[float(gain)], root.reshape(-1)])
    return CompiledSpec(kind, weight.shape[0], constants, root.ndim == 2, live)


class Driven(Targeted):
    """The feed-forward setters of a task with ``feedforward`` and ``scalable`` fields of
    :attr:`_FF_SIZE` entries (the position, orientation and pose tasks), and the task's live
    values for the compiled step (:class:`CompiledSpec`: ``[target (_TARGET_SIZE), ff, flag,
    scalable, flag]``, written by the setters)."""

    _FF_SIZE: ClassVar[int]
    _TARGET_SIZE: ClassVar[int]
    if TYPE_CHECKING:
        _live: np.ndarray
        target: Any
        feedforward: Any
        scalable: Any

    def set_feedforward(self, feedforward: object | None) -> None:
        """Replace the feed-forward ``feedforward`` (checked: finite, real, the task's size;
        ``None`` removes it), in place from the next ``compute`` on."""
        self._set_optional("feedforward", feedforward)

    def set_scalable(self, scalable: object | None) -> None:
        """Replace the scalable feed-forward ``scalable`` (as :meth:`set_feedforward`)."""
        self._set_optional("scalable", scalable)

    def _set_optional(self, field: str, value: object | None) -> None:
        f = self._FF_SIZE
        at = self._TARGET_SIZE + (0 if field == "feedforward" else f + 1)
        live = self._live
        if value is None:
            object.__setattr__(self, field, None)
            live[at + f] = 0.0
            return
        overwrite(self, field, check_vector(f"{type(self).__name__}.{field}", value, f))
        live[at : at + f] = getattr(self, field)
        live[at + f] = 1.0

    def _start_live(self) -> None:
        """The live values from the fields (end of ``__post_init__``)."""
        t, f = self._TARGET_SIZE, self._FF_SIZE
        live = np.zeros(t + 2 * f + 2)
        object.__setattr__(self, "_live", live)
        self._live_target()
        for at, value in ((t, self.feedforward), (t + f + 1, self.scalable)):
            if value is not None:
                live[at : at + f] = value
                live[at + f] = 1.0

    def _live_target(self) -> None:
        """The target into the live values (after a ``set_target``)."""
        self._live[: self._TARGET_SIZE] = self.target.reshape(-1)


def weight_sqrt(weight: np.ndarray) -> np.ndarray:
    """``W^{1/2}``: elementwise for a diagonal ``(m,)`` weight, the symmetric square root
    ``Q diag(√max(λ, 0)) Qᵀ`` of an ``(m, m)`` one.

    The root of a float64 weight of at most 1024 entries is kept, keyed on its shape and values
    (a task's constant weight is rooted once); the result is read-only then.
    """
    if not _is_f64(weight) or weight.size > _CACHED_WEIGHT:
        return _weight_sqrt(np.asarray(weight, dtype=float))
    return _cached_sqrt(weight.shape, weight.tobytes())


def _weight_sqrt(weight: np.ndarray) -> np.ndarray:
    if weight.ndim == 1:
        return np.sqrt(weight)
    lam, vec = np.linalg.eigh(weight)
    return (vec * np.sqrt(np.maximum(lam, 0.0))) @ vec.T


@functools.lru_cache(maxsize=_CACHE_SIZE)
def _cached_sqrt(shape: tuple[int, ...], data: bytes) -> np.ndarray:
    return _frozen(_weight_sqrt(np.frombuffer(data).reshape(shape)))


@functools.lru_cache(maxsize=_CACHE_SIZE)
def _valid_weight(shape: tuple[int, ...], data: bytes) -> bool:
    """Whether a float64 weight of ``shape`` and these values passes :func:`check_weight`."""
    try:
        check_weight("weight", np.frombuffer(data).reshape(shape), shape[0])
    except InvalidInputError:
        return False
    return True


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


@functools.lru_cache(maxsize=_CACHE_SIZE)
def identity(n: int) -> np.ndarray:
    """``I_n`` (n, n), read-only (shared by the tasks' rows)."""
    return _frozen(np.eye(n))


@functools.lru_cache(maxsize=_CACHE_SIZE)
def filled(n: int, value: float) -> np.ndarray:
    """``(n,)`` of ``value``, read-only (shared by the tasks' rows)."""
    return _frozen(np.full(n, value))


def zeros(n: int) -> np.ndarray:
    """``(n,)`` zeros, read-only (shared by the tasks' rows)."""
    return filled(n, 0.0)


def ones(n: int) -> np.ndarray:
    """``(n,)`` ones, read-only (shared by the tasks' rows)."""
    return filled(n, 1.0)


def _is_f64(x: object) -> bool:
    return x.__class__ is np.ndarray and x.dtype is _F64


def _checked_fits(rows: CheckedRows, n: int) -> bool:
    """Whether a built-in task's rows have width ``n`` and a valid weight of their height."""
    jac, w = rows.jacobian, rows.weight
    return jac.shape[1] == n and w.shape[0] == jac.shape[0] and _known_weight(w)


def _known_weight(w: np.ndarray) -> bool:
    """Whether the float64 weight ``w`` (1-D or 2-D) passes :func:`check_weight` (kept)."""
    return w.size <= _CACHED_WEIGHT and _valid_weight(w.shape, w.tobytes())


def _clean(rows: TaskRows, n: int) -> bool:
    """Whether ``rows`` already is what :func:`check_rows` returns: float64 arrays of the right
    shapes, a weight that passes :func:`check_weight`, finite values (one sum of them all: a
    NaN or an infinity makes it non-finite). ``False`` sends the rows to the full check."""
    jac, u, w, us = rows.jacobian, rows.velocity, rows.weight, rows.scalable
    if not (_is_f64(jac) and jac.ndim == 2 and jac.shape[1] == n and jac.shape[0] > 0):
        return False
    m = jac.shape[0]
    if not (_is_f64(u) and u.shape == (m,) and _is_f64(w) and w.ndim in (1, 2)):
        return False
    if w.shape[0] != m or not _known_weight(w):
        return False
    total = _add(jac, None) + _add(u, None)
    if us is not None:
        if not (_is_f64(us) and us.shape == (m,)):
            return False
        total += _add(us, None)
    return math.isfinite(total)


def check_rows(label: str, rows: Any, n: int) -> TaskRows:
    """Validate what a task's ``compute`` returned (shapes against ``n``, finite values).

    Rows that already are float64 arrays of the right shapes with finite values and a valid
    weight (:func:`_clean`), or a built-in task's :class:`CheckedRows` of width ``n`` and a
    valid weight, are returned as they are; any other rows go through the full conversion and
    checks, which raise :class:`~qpik.errors.InvalidInputError` naming ``label`` and the field.
    """
    cls = rows.__class__
    if cls is CheckedRows and _checked_fits(rows, n):
        return rows
    if cls is TaskRows and _clean(rows, n):
        return rows
    if not isinstance(rows, TaskRows):
        raise InvalidInputError(
            f"{label}.compute must return a qpik.tasks.TaskRows, got {type(rows).__name__}"
        )
    jac = np.asarray(rows.jacobian, dtype=float)
    if jac.ndim != 2 or jac.shape[1] != n or jac.shape[0] == 0:
        raise InvalidInputError(f"{label}: jacobian must have shape (m, {n}), got {jac.shape}")
    if not np.all(np.isfinite(jac)):
        raise InvalidInputError(f"{label}: jacobian must be finite, got {short_repr(jac)}")
    m = jac.shape[0]
    u = check_vector(f"{label}: velocity", rows.velocity, m)
    w = check_weight(f"{label}: weight", rows.weight, m)
    us = check_optional_vector(f"{label}: scalable", rows.scalable, m)
    return TaskRows(jac, u, w, us)


class TaskLike(Protocol):
    """What ``step(tasks=...)`` takes: a :class:`Task`, or any object with ``compute``."""

    def compute(self, robot: Robot, q: np.ndarray) -> TaskRows:
        """The task's rows at configuration ``q`` (n,) [rad] of ``robot``."""
        ...


#: ``step(tasks=...)``: one weighted level (a flat list of tasks) or strict levels (a list of
#: lists of tasks, the first highest). ``Sequence[object]`` too: mypy types a list of lists of
#: different task classes (``[[PoseTask(...)], [PostureTask(...)]]``) as ``list[object]``; the
#: step checks every entry when it runs.
TaskLevels = Sequence[TaskLike] | Sequence[Sequence[TaskLike]] | Sequence[object]
