r"""Priority levels: from a list of tasks to the sequence of QPs of one step, and their solution.

``tasks`` is a flat list (one **weighted** level) or a list of lists (**strict** levels, the
first highest, any number). A level's tasks are stacked into rows ``A = [W_t^{1/2} J_t]``,
``b = [W_t^{1/2} u_t]`` (:func:`qpik.qp.stack_level`).

Weighted (one level)
    .. math:: \min_v \tfrac12\|A v - b\|^2 + \tfrac12\lambda^2\|v - z\|^2

    under the box and the limit rows, ``λ`` the controller's damping (``config.damping`` or
    ``damping=``), ``z`` the sum of the level's null-space terms
    (:class:`~qpik.tasks.ManipulabilityTask`; 0 without). One task with ``W = I`` and no bound
    active gives exactly ``dls_step(J, u, λ, z)`` (``docs/design.md`` §3–§4).

Strict (levels ``L_1 > L_2 > … > L_K``)
    Stage 1 solves the first level alone, regularised by ``ε = config.strict_regularization``:

    .. math:: \min_v \tfrac12\|A_1 v - b_1\|^2 + \tfrac12\varepsilon^2\|v\|^2
              \quad\text{s.t. box, limit rows.}

    Stage ``k`` solves level ``k`` the same way (with ``ε ≥`` :data:`LOWER_REGULARIZATION`,
    which conditions the directions the level does not see and shifts its own optimum by
    ``~ε²/σ²`` relative) over the velocities that keep every level
    above at the values of the previous stage's solution ``v̄``: ``v = v̄ + N y``, ``N`` an
    orthonormal basis of the directions the stacked upper rows leave free
    (:func:`qpik.qp.keep_levels`), the box and the limit rows becoming rows on ``y``
    (:func:`qpik.qp.level_qp`). This is the lexicographic optimum: a level's objective is
    strictly convex in its task velocity ``A_i v``, so its optimal set is exactly
    ``{A_i v = A_i v̄}``, here kept by construction whatever the solver's accuracy (no
    tolerance rows ``|A_i v − A_i v̄| ≤ δ`` that an inexact solver would find infeasible, and
    ``y = 0`` is always feasible). Near a singularity the weak directions get some room:
    along right singular vector ``V_j`` of the upper rows, ``|V_jᵀ(v − v̄)| ≤ τ/σ_j``
    (``τ =`` :data:`TASK_TOL`) when that is at least :data:`SLAB_WIDTH` (box bounds on ``y``,
    wide enough for any solver), free when it covers the whole box (a lost rank), so the
    stages stay well-posed at singularities; each level above moves by at most ``√d · τ``.
    If the last level's null-space terms (or the ``u`` form's ``z``) give a ``z``, a final
    stage solves ``min ½‖v − z‖²`` the same way: the projection of ``z`` onto what the levels
    leave free. ``λ`` does not enter the strict form: a strict level is damped by a
    :class:`~qpik.tasks.DampingTask` in it (``weight = λ²``). Level ``k``'s problem does not
    depend on the levels below it, so adding levels below never changes the ones above, and
    with no bound active and ``ε → 0`` the cascade is the classical null-space projection
    (Siciliano–Slotine).

Scalable feed-forward (first level only)
    A task's ``scalable`` part ``u_s`` enters as ``b + s b_s`` with one variable
    ``s ∈ [0, 1]``: first ``s = 1``; if that leaves a bound active, the scaled QP of
    :func:`qpik.qp.weighted_qp` (``ε = max(strict_regularization, 1e-7)``) lets ``s`` drop to
    what the box allows while the achieved velocity keeps its direction.

A stage is not solved when no direction is left free, or when its centre ``y = 0`` already
satisfies its KKT conditions (:func:`center_is_optimal`: the levels above pressed ``v̄`` into
a vertex of the box, where solvers meet a degenerate active set). If stage 1 fails
the controller uses its closed-form fallback; if a later stage fails, the last solved stage's
solution is kept (status FALLBACK, the message names the stage).

The formulas of a lower stage (the keep rule, its rows, the centre check, lift and snap) are the
kernels of :mod:`qpik.compiled.strict_kernels`. The compiled strict step of the ``u`` form
(:mod:`qpik.compiled.general_kernels`) and the compiled cascade of the tasks form, any number of
levels, weighted or strict (:mod:`qpik.compiled.levels_kernels`, driven by
:class:`qpik.engine.levels.LevelsStep`; every stage with daqp's C routines, or assembled there
and solved by another solver), and the whole step of a list of built-in tasks
(:mod:`qpik.engine.tasks`, rows included) run the same kernels in the order of
:meth:`Cascade.strict`;
this cascade is their reference and, whenever they cannot decide (a solver failure), their
fallback.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from .bounds import JointBox
from .compiled import strict_kernels
from .compiled.strict_kernels import KKT_TOL as KKT_TOL
from .compiled.strict_kernels import LOWER_REGULARIZATION, SLAB_WIDTH, TASK_TOL
from .errors import InvalidInputError
from .limits.base import infeasibility
from .qp import LevelRows, keep_levels, level_qp, stack_level
from .solvers import QP
from .step import ACTIVE_TOL, BOX_VIOLATION_TOL, LevelReport
from .tasks.base import check_rows, weight_sqrt

if TYPE_CHECKING:  # pragma: no cover
    from .robots.protocol import Robot


@dataclass(frozen=True)
class Levels:
    """Parsed ``tasks``: the task lists of each level and whether the levels are strict."""

    levels: tuple[tuple[Any, ...], ...]
    strict: bool


def parse_levels(tasks: object) -> Levels:
    """Check the structure of ``tasks`` (a flat list, or a list of non-empty lists of tasks).

    Raises :class:`~qpik.errors.InvalidInputError` for a single task instead of a list, an empty
    list or level, a list mixing tasks and lists, nesting deeper than two, an object without a
    ``compute`` method, or a null-space term outside the last level.
    """
    if not isinstance(tasks, (list, tuple)):
        raise InvalidInputError(
            f"tasks must be a list of tasks (one weighted level) or a list of lists (strict "
            f"levels), got {type(tasks).__name__}"
        )
    if len(tasks) == 0:
        raise InvalidInputError("tasks must not be empty")
    nested = [isinstance(t, (list, tuple)) for t in tasks]
    if any(nested) and not all(nested):
        kinds = ["list" if n else type(t).__name__ for t, n in zip(tasks, nested, strict=True)]
        raise InvalidInputError(
            f"tasks mixes levels (lists) and tasks at the top: {kinds}; give either one flat "
            "list of tasks (one weighted level) or a list of lists (strict levels)"
        )
    strict = all(nested)
    levels = tuple(tuple(level) for level in tasks) if strict else (tuple(tasks),)
    for k, level in enumerate(levels):
        if len(level) == 0:
            raise InvalidInputError(f"tasks level {k} is empty")
        for j, task in enumerate(level):
            where = f"tasks[{k}][{j}]" if strict else f"tasks[{j}]"
            if isinstance(task, (list, tuple)):
                raise InvalidInputError(f"{where} is a list: levels nest one deep at most")
            if not callable(getattr(task, "compute", None)):
                raise InvalidInputError(
                    f"{where} must be a task (an object with compute(robot, q) -> TaskRows), "
                    f"got {type(task).__name__}"
                )
            if getattr(task, "nullspace", False) and k != len(levels) - 1:
                raise InvalidInputError(
                    f"{where} ({type(task).__name__}) is a null-space term; it belongs to the "
                    f"last level (level {len(levels) - 1}), got level {k}"
                )
    return Levels(levels, strict)


def evaluate_levels(
    parsed: Levels, robot: Robot, q: np.ndarray
) -> tuple[list[LevelRows], np.ndarray | None]:
    """Every task's rows at ``q``, checked and stacked per level; ``z`` (n,) or None.

    A level made only of null-space terms gives no rows (only ``z``). Raises
    :class:`~qpik.errors.InvalidInputError` naming the task for wrong shapes, non-finite rows,
    a bad weight, a null-space term with ``J ≠ I``, or a scalable part below the first level.
    """
    n = q.shape[0]
    out: list[LevelRows] = []
    z: np.ndarray | None = None
    eye = np.eye(n)
    for k, level in enumerate(parsed.levels):
        rows = []
        for j, task in enumerate(level):
            where = f"tasks[{k}][{j}]" if parsed.strict else f"tasks[{j}]"
            label = f"{where} ({type(task).__name__})"
            r = check_rows(label, task.compute(robot, q), n)
            if getattr(task, "nullspace", False):
                if r.jacobian.shape != (n, n) or not np.array_equal(r.jacobian, eye):
                    raise InvalidInputError(f"{label}: a null-space term must give J = I")
                z = r.velocity if z is None else z + r.velocity
                continue
            if r.scalable is not None and k > 0:
                raise InvalidInputError(
                    f"{label}: a scalable feed-forward is supported on the first level only"
                )
            rows.append(r)
        if rows:
            out.append(stack_level(rows))
    if not out and (parsed.strict or z is None):
        raise InvalidInputError("tasks has no task with rows (only null-space terms)")
    return out, z


@dataclass(frozen=True)
class CascadeResult:
    """A solved step: ``v`` (None when the closed-form fallback is due), the scale ``s``, the
    message of a failed stage, whether a substitute (a stage's solution) was used, and the
    number of levels solved."""

    v: np.ndarray | None
    scale: float
    message: str
    fallback: bool
    solved: int

    def explained(
        self, box: JointBox, G: np.ndarray | None, h: np.ndarray | None, h_lo: np.ndarray | None
    ) -> CascadeResult:
        """This result, its message led by why the limit rows ``h_lo ≤ G v ≤ h`` cannot be met
        in the box when no stage was solved and they cannot
        (:func:`qpik.limits.base.infeasibility`)."""
        if self.v is not None or G is None or h is None:
            return self
        why = infeasibility(G, h, h_lo, box.lo, box.hi)
        if not why:
            return self
        return replace(self, message=f"{why} (solver: {self.message})")


#: ``run(stage, qp) -> (x or None, message)``: solve ``qp`` with the solver of ``stage``
Runner = Callable[[int, QP], "tuple[np.ndarray | None, str]"]


@dataclass(frozen=True)
class Cascade:
    """The data of one step's stages (module doc) and the solver access."""

    box: JointBox
    run: Runner
    regularization: float  # ε [row units]
    scale_weight: float
    G: np.ndarray | None = None
    h: np.ndarray | None = None
    h_lo: np.ndarray | None = None

    def _qp(self, rows: LevelRows, z: np.ndarray, reg: float, **kw: Any) -> QP:
        return level_qp(
            rows, z, reg, self.box, G=self.G, h=self.h, h_lo=self.h_lo,
            scale_weight=self.scale_weight, **kw,
        )  # fmt: skip

    def first(
        self, rows: LevelRows, z: np.ndarray, reg: float
    ) -> tuple[np.ndarray | None, float, str]:
        """Stage 1 (or the weighted level): ``(x, s, message)``, task scaling included."""
        if rows.scalable is None:
            x, msg = self.run(0, self._qp(rows, z, reg))
            return x, 1.0, msg
        full = LevelRows(rows.A, rows.b + rows.scalable, None, rows.W)
        x, msg = self.run(0, self._qp(full, z, reg))
        box = self.box
        if x is None or not np.any((x <= box.lo + ACTIVE_TOL) | (x >= box.hi - ACTIVE_TOL)):
            return x, 1.0, msg
        eps = max(self.regularization, 1e-7)
        xs, msg = self.run(0, self._qp(rows, z, eps, scalable=True))
        if xs is None:
            return None, 1.0, msg
        n = rows.A.shape[1]
        return xs[:n], float(np.clip(xs[n], 0.0, 1.0)), msg

    def weighted(self, rows: LevelRows, z: np.ndarray, damping: float) -> CascadeResult:
        """One weighted level (module doc)."""
        x, s, msg = self.first(rows, z, damping)
        return CascadeResult(x, s, msg, False, 0 if x is None else 1)

    def strict(self, levels: Sequence[LevelRows], z: np.ndarray | None) -> CascadeResult:
        """Strict levels, then the ``z`` stage if ``z`` is given (module doc)."""
        n = levels[0].A.shape[1]
        zero = np.zeros(n)
        x, s, msg = self.first(levels[0], zero, self.regularization)
        if x is None:
            return CascadeResult(None, s, msg, False, 0)
        v = _snap(x, self.box)
        blocks = [levels[0].kept]
        stages: list[tuple[LevelRows, np.ndarray, float]] = [
            (rows, zero, max(self.regularization, LOWER_REGULARIZATION)) for rows in levels[1:]
        ]
        if z is not None:
            stages.append((LevelRows(np.zeros((0, n)), np.zeros(0)), z, 1.0))
        for k, (rows, zk, reg) in enumerate(stages, start=1):
            keep = keep_levels(blocks, v, self.box, task_tol=TASK_TOL, min_width=SLAB_WIDTH)
            qp = None if keep.pinned else self._qp(rows, zk, reg, keep=keep)
            if qp is not None and not center_is_optimal(qp):
                y, msg = self.run(k, qp)
                vk = None if y is None else keep.lift(y)
                if vk is not None and not self.box.contains(vk, BOX_VIOLATION_TOL):
                    vk, msg = None, f"stage {k + 1} solution outside the box"
                if vk is None:
                    text = f"strict stage {k + 1} failed, stage {k} solution used: {msg}"
                    return CascadeResult(v, s, text, True, min(k, len(levels)))
                v = _snap(vk, self.box)
            if rows.A.shape[0]:
                blocks.append(rows.kept)
        return CascadeResult(v, s, "", False, len(levels))


def center_is_optimal(qp: QP) -> bool:
    r"""Whether ``y = 0`` (the previous stage's solution) already solves the stage ``qp``.

    The KKT conditions at ``y = 0`` with the rows active there (``h_i = 0``: upper, ``h_lo,i
    = 0``: lower): :math:`c = -\sum_{U} \mu_i g_i + \sum_{L} \nu_i g_i`, ``μ, ν ≥ 0``,
    checked by non-negative least squares to :data:`KKT_TOL`
    (:func:`~qpik.compiled.strict_kernels.center_is_optimal_kernel`, Lawson–Hanson).
    Sufficient for this convex QP.
    A solution pressed into a vertex of the box by the levels above (more active rows than free
    directions) is such a point, and the one where active-set and interior-point solvers
    meet a degenerate vertex; this answers it exactly without them.
    """
    if qp.G is None or qp.h is None:
        return False
    return bool(
        strict_kernels.kernels().center_is_optimal_kernel(
            _vec(qp.G), _vec(qp.h), _vec(qp.row_lower()), _vec(qp.c)
        )
    )


def _snap(v: np.ndarray, box: JointBox) -> np.ndarray:
    """``v`` clipped into the box, and put exactly on the edges it is within ``ACTIVE_TOL``
    of (:func:`~qpik.compiled.strict_kernels.snap_kernel`): the next stage's rows
    ``v_lo − v̄ ≤ N y`` then have exact zeros for the active joints, instead of rounding noise
    that inexact solvers read as a tiny infeasibility."""
    out = np.empty(v.shape[0])
    strict_kernels.kernels().snap_kernel(_vec(v), _vec(box.lo), _vec(box.hi), out)
    return out


def _vec(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float)


def level_reports(
    levels: Sequence[LevelRows], v: np.ndarray, scale: float
) -> tuple[LevelReport, ...]:
    """One :class:`~qpik.step.LevelReport` per level with rows (weighted rows, ``W^{1/2}``)."""
    out = []
    for k, rows in enumerate(levels):
        w_half = None if rows.W is None else weight_sqrt(rows.W)
        achieved = rows.A @ v
        commanded = rows.b if rows.scalable is None or k else rows.b + scale * rows.scalable
        if w_half is not None:
            achieved, commanded = w_half @ achieved, w_half @ commanded
        out.append(LevelReport(achieved, commanded, float(np.linalg.norm(achieved - commanded))))
    return tuple(out)
