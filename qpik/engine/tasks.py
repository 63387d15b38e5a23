"""The tasks form's step in one kernel call: :class:`TaskProgram`.

A program is made once for one list of built-in tasks (every task has a ``compiled_spec``: the
tasks of :mod:`qpik.tasks`, not a subclass with its own ``compute``) on a robot with compiled
kinematics (a DH chain or a URDF tree chain), a daqp controller with daqp's C routines bound
and no limit rows. It packs the tasks' kinds, weights' roots and gains, the robot's parameters,
the limits and the cascade's workspace into flat arrays. Each step then gathers the tasks' live
values (their targets and feed-forwards, which their setters keep in their own arrays) with one
``numpy.concatenate`` and makes one call of :func:`qpik.compiled.tasks_kernels.tasks_daqp`: the
rows, the box, the cascade, the clip, the status and the level reports, the same formulas and
order as the general path (:meth:`qpik.controller.QPController.step`), which remains the
reference and takes over whenever the kernel does not answer (bad input, a daqp failure).

The controller keeps a few programs, matched to ``tasks`` by equality of the lists (the
tasks compare by identity): the same task objects in the same levels, in a list made anew every
cycle or kept, find their program.
"""

from __future__ import annotations

import functools
import itertools
import time
from typing import Any

import numpy as np

from ..hierarchy import parse_levels
from ..limits.relax import Relaxed
from ..solvers import make_solver
from ..step import LevelReport, StepStatus
from .results import EXITFLAG, STATUSES, UNSET, HotStepResult, relax_on_out

_pc = time.perf_counter
_empty = np.empty
_EMPTY = np.zeros(0)
_new = object.__new__
_UNREACHABLE = StepStatus.UNREACHABLE
#: programs a controller keeps (the oldest goes)
MAX_PROGRAMS = 8
#: workspaces (numbers of limit rows) a program keeps
MAX_SPACES = 16
#: programs a controller makes at most (:class:`Programs`)
MAX_BUILDS = 64


def snapshot(tasks: object) -> Any:
    """A copy of the list structure of ``tasks`` (the same task objects), or ``None`` for
    anything but a list or tuple of tasks or of lists or tuples of tasks."""
    kind = tasks.__class__
    if kind is not list and kind is not tuple:
        return None
    out = []
    for item in tasks:  # type: ignore[attr-defined]
        inner = item.__class__
        out.append(inner(item) if inner is list or inner is tuple else item)
    return kind(out)


def _ordered(specs: list[list[Any]]) -> list[tuple[int, Any]]:
    """The specs in the program's order, each with its row level: the tasks with rows level by
    level (levels without rows skipped), then the null-space terms (level -1)."""
    row_levels = [[s for s in level if s.rows] for level in specs]
    row_levels = [level for level in row_levels if level]
    flat = [(k, s) for k, level in enumerate(row_levels) for s in level]
    return flat + [(-1, s) for level in specs for s in level if s.rows == 0]


def _flat(specs: list[list[Any]]) -> list[Any]:
    return [s for _k, s in _ordered(specs)]


class TasksStepResult(HotStepResult):
    """A :class:`~qpik.controller.StepResult` of a :class:`TaskProgram` step: the fields of
    :class:`~qpik.engine.results.HotStepResult`, and ``levels`` built from the same buffer on
    first access (``functools.cached_property``: the dataclass default ``()`` is a class
    attribute, which a ``__getattr__`` would never see)."""

    @functools.cached_property
    def levels(self) -> tuple[LevelReport, ...]:
        """One :class:`~qpik.step.LevelReport` per level with rows, views of the buffer."""
        d = self.__dict__
        out, (n, rows, offsets) = d["v"].base, d["_layout"]
        o = 7 * n + 10
        return tuple(
            LevelReport(
                out[o + lo : o + hi],
                out[o + rows + lo : o + rows + hi],
                float(out[o + 2 * rows + k]),
            )
            for k, (lo, hi) in enumerate(itertools.pairwise(offsets))
        )


class TaskProgram:
    """One list of tasks packed for :func:`~qpik.compiled.tasks_kernels.tasks_daqp` (module
    doc). Made by :meth:`build`; :meth:`step` returns ``None`` whenever the general path has to
    run the step."""

    def __init__(
        self, controller: Any, tasks: Any, specs: list[list[Any]], strict: bool, arrays: Any,
        settings: Any,
    ) -> None:  # fmt: skip
        from ..compiled import levels_kernels as lk
        from ..compiled import tasks_kernels as tk
        from ..compiled.qp_kernels import PRESSED_TOL
        from .levels import LevelSpace

        cfg, limits, n = controller.config, controller.limits, controller.n
        self.tasks = tasks
        self.limits = limits
        self.signature = signature(specs, strict)
        self.solver = controller.solver
        row_levels = [[s for s in level if s.rows] for level in specs]
        row_levels = [level for level in row_levels if level]
        has_z = any(s.rows == 0 for level in specs for s in level)
        sizes = [sum(s.rows for s in level) for level in row_levels]
        rows, rows0, levels = sum(sizes), sizes[0], len(row_levels)
        stages = levels - 1 + int(has_z) if strict else 0
        flat = _ordered(specs)
        offsets = np.zeros(levels + 1, dtype=np.int64)
        np.cumsum(sizes, out=offsets[1:])
        itab = np.zeros(tk.I_HEADER + tk.TASK_INTS * len(flat) + 2 * levels + 1, dtype=np.int64)
        consts, lives = [], []
        c_at, l_at, r_at = 0, 0, np.zeros(levels, dtype=np.int64)
        for t, (k, s) in enumerate(flat):
            row = tk.I_HEADER + tk.TASK_INTS * t
            r0 = int(offsets[k] + r_at[k]) if k >= 0 else 0
            if k >= 0:
                r_at[k] += s.rows
            itab[row : row + tk.TASK_INTS] = (s.kind, k, r0, s.rows, l_at, c_at, s.full_weight)
            consts.append(s.constants)
            c_at += s.constants.shape[0]
            if s.live is not None:
                lives.append(s.live)
                l_at += s.live.shape[0]
        at = tk.I_HEADER + tk.TASK_INTS * len(flat)
        itab[at : at + levels + 1] = offsets
        packed = arrays.packed()
        itab[tk.TASKS_], itab[tk.LEVELS_], itab[tk.ROWS_], itab[tk.ROWS0_] = (
            len(flat),
            levels,
            rows,
            rows0,
        )
        itab[tk.STAGES_], itab[tk.STRICT_], itab[tk.OFFSETS_] = stages, int(strict), at
        itab[tk.CONSTS_], itab[tk.LIVE_], itab[tk.ROBOT_] = c_at, l_at, packed.shape[0]
        itab[tk.HAS_Z] = int(has_z or not strict)  # the weighted level always has a z (0 without)
        fbuf = np.zeros(tk.fbuf_size.py_func(n, rows, rows0, c_at, l_at, packed.shape[0]))
        regions = tk.fbuf_regions.py_func(fbuf, n, rows, rows0, c_at, l_at, packed.shape[0])
        c, live, rp, *_, lim, _kin, params = regions[:10]
        self._given, self._given_at = regions[16], tk.GIVEN_
        c[:] = np.concatenate(consts)
        rp[:] = packed
        lim[0], lim[1], lim[2], lim[3] = limits.q_min, limits.q_max, limits.v_max, limits.a_max
        lim[4] = np.inf if limits.j_max is None else limits.j_max
        lim[5] = np.minimum(limits.a_max * cfg.dt * cfg.dt, PRESSED_TOL)
        params[:] = (
            float(cfg.damping), float(cfg.strict_regularization), float(cfg.scale_weight),
            float(strict), float(cfg.dt), 0.0, float(arrays.kind), 0.0,
        )  # fmt: skip
        use_jerk = cfg.use_jerk
        self._jerk_auto = use_jerk is None and limits.j_max is not None
        params[5] = float(bool(use_jerk) and limits.j_max is not None)
        self._params = params
        self._lam = float(cfg.damping)
        self._strict = strict
        self._lives = lives
        self._live = live
        self._itab, self._fbuf = itab, fbuf
        # one workspace per number of limit rows (the oldest goes past MAX_SPACES)
        self._make_space = lambda p: LevelSpace(n, tuple(sizes), (False,) * levels, p, stages,
                                                settings)  # fmt: skip
        self._spaces: dict[int, Any] = {0: self._make_space(0)}
        self._no_rows = (np.zeros((0, n)), _EMPTY)
        self._phase1: Any = None  # the relaxation's solver (made on first use)
        self._out_size = tk.result_size.py_func(n, rows)
        self._layout = (n, rows, tuple(int(o) for o in offsets))
        self._kernel = tk.tasks_daqp()
        self._codes = (lk.DONE, lk.FAILED, lk.FAILED_QP)
        #: steps this program answered
        self.answered = 0
        assert tk.PARAMS == params.shape[0]

    def rebind(self, tasks: Any, specs: list[list[Any]]) -> None:
        """Serve ``tasks`` (a snapshot) of this program's :attr:`signature`: their live
        values from now on."""
        self.tasks = tasks
        self._lives = [s.live for s in _flat(specs) if s.live is not None]

    def matches(self, tasks: object) -> bool:
        """Whether ``tasks`` are this program's (the same objects in the same levels)."""
        try:
            return bool(tasks == self.tasks)
        except Exception:  # an entry whose == does not give a truth value
            return False

    def reset(self) -> None:
        """Forget the daqp workspaces' warm starts."""
        for space in self._spaces.values():
            space.reset()

    def step(
        self, q: object, v_prev: object, a_prev: object | None, damping: float | None,
        G: np.ndarray | None = None, h: np.ndarray | None = None, soft: Any = True,
    ) -> TasksStepResult | None:  # fmt: skip
        """One step (arguments as :meth:`~qpik.controller.QPController.step`; ``G v ≤ h``
        limit rows (p, n), (p,) C-contiguous float64, e.g. a collision limit's, ``soft`` which
        of them are relaxable: a bool for all, or a (p,) bool array), or ``None``: the general
        path runs the step. Relaxable rows the box cannot meet are relaxed as on the general
        path (:meth:`_relax`), and the kernel runs again."""
        t0 = _pc()
        lives = self._lives
        if lives:
            np.concatenate(lives, out=self._live)
        params = self._params
        lam = self._lam if damping is None else damping
        if lam == 0.0 and not self._strict:
            return None  # λ = 0 turns one weighted level strict: the general path's rule
        params[0] = lam
        if self._jerk_auto:
            params[5] = 0.0 if a_prev is None else 1.0
        if G is None or h is None:
            G, h = self._no_rows
        p = G.shape[0]
        space = self._spaces.get(p)
        if space is None:
            if len(self._spaces) >= MAX_SPACES:
                del self._spaces[next(iter(self._spaces))]
            space = self._spaces[p] = self._make_space(p)
        out = _empty(self._out_size)
        ws = space.ws
        try:
            code = self._kernel(
                q, v_prev, _EMPTY if a_prev is None else a_prev, self._itab, self._fbuf, ws,
                space.handles, out, G, h,
            )  # fmt: skip
        except TypeError:  # an argument the compiled signature does not take
            return None
        done, failed, failed_qp = self._codes
        relaxed, fallback = None, ""
        if code != done:
            if code != failed:
                return None
            space.reset(int(ws[failed_qp]))
            if p == 0:
                return None
            # the rows do not fit the box: relaxed as on the general path, the step again
            relaxed = self._relax(out, G, h, soft)
            if relaxed is None:
                return None
            flag = space.handles[0].view(np.int32)
            flag[EXITFLAG] = UNSET
            code = self._kernel(
                q, v_prev, _EMPTY if a_prev is None else a_prev, self._itab, self._fbuf, ws,
                space.handles, out, G, relaxed.h,
            )  # fmt: skip
            if code != done:
                if code != failed:
                    return None
                index, exitflag = int(ws[failed_qp]), int(flag[EXITFLAG])
                space.reset(index)
                if index != 0 or exitflag == UNSET:
                    return None  # a later stage's failure, or daqp's setup: the general path
                # the first QP has no point all the same: the relaxed rows' point (the general
                # path's fallback), reported by the kernel
                fallback = f"daqp exitflag {exitflag}"
                self._given[:] = relaxed.v_safe
                params[self._given_at] = 1.0
                try:
                    code = self._kernel(
                        q, v_prev, _EMPTY if a_prev is None else a_prev, self._itab,
                        self._fbuf, ws, space.handles, out, G, relaxed.h,
                    )  # fmt: skip
                finally:
                    params[self._given_at] = 0.0
                if code != done:
                    return None
        n = self._layout[0]
        scale, solved, status_code, unreachable = out[7 * n + 6 : 7 * n + 10].tolist()
        res = _new(TasksStepResult)
        d = res.__dict__
        d["v"] = out[:n]
        d["status"] = status = STATUSES[int(status_code)]
        d["scale"] = scale
        d["levels_solved"] = int(solved)
        d["_layout"] = self._layout
        if unreachable != 0.0 or status is _UNREACHABLE:
            d["unreachable"] = True
        if relaxed is not None:
            d["relaxation"] = relaxed.amount
            if fallback:
                d["status"] = StepStatus.FALLBACK
                d["message"] = f"{relaxed.message}; {fallback}"
            else:
                d["status"] = StepStatus.RELAXED
                d["message"] = relaxed.message
        self.answered += 1
        d["solve_time"] = _pc() - t0
        return res

    def _relax(self, out: np.ndarray, G: np.ndarray, h: np.ndarray, soft: Any) -> Relaxed | None:
        """The relaxable rows on the step's box (:func:`~qpik.engine.results.relax_on_out`),
        with this program's phase-1 solver."""
        if self._phase1 is None:
            self._phase1 = make_solver("daqp")
        return relax_on_out(out, self._layout[0], G, h, soft, self._phase1)


def program_specs(n: int, snap: Any) -> tuple[list[list[Any]], bool] | None:
    """Each task's :class:`~qpik.tasks.base.CompiledSpec` by level, and whether the levels are
    strict; ``None`` when a task has no compiled form (a user's task, a subclass with its own
    ``compute``), no task has rows, or the list is not valid (the general path says why)."""
    try:
        parsed = parse_levels(snap)
    except Exception:  # the general path raises it
        return None
    specs: list[list[Any]] = []
    for level in parsed.levels:
        out = []
        for task in level:
            spec_of = getattr(task, "compiled_spec", None)
            spec = None if spec_of is None else spec_of(n)
            if spec is None:
                return None
            out.append(spec)
        specs.append(out)
    if not any(s.rows for level in specs for s in level):
        return None
    return specs, parsed.strict


def signature(specs: list[list[Any]], strict: bool) -> tuple[Any, ...]:
    """What a program is made of but the tasks' live values: levels, kinds, rows, weights'
    roots and gains. Two lists of the same signature share one program (rebound)."""
    return (strict, *(tuple((s.kind, s.rows, s.full_weight, s.constants.tobytes(),
                             0 if s.live is None else s.live.shape[0]) for s in level)
                      for level in specs))  # fmt: skip


class Programs:
    """The task programs of one controller (at most :data:`MAX_PROGRAMS`, the oldest goes).

    A list of tasks gets its program on first use; the same task objects find it again, in a
    list kept or made anew. A list of new task objects of a known signature (:func:`signature`:
    ``with_target`` every cycle) rebinds that signature's program to them, at the cost of their
    specs. A controller that has made :data:`MAX_BUILDS` programs (lists of ever new
    signatures, e.g. a gain changed every cycle) makes no more: such lists take the general
    path, whose step costs less than a program's construction."""

    def __init__(self, controller: Any, arrays: Any, settings: Any) -> None:
        self._controller = controller
        self._arrays, self._settings = arrays, settings
        self._entries: list[list[Any]] = []  # [snapshot, program or None]
        self._builds = 0
        self._limits: Any = controller.limits
        #: steps answered by programs no longer kept
        self.dropped = 0

    @classmethod
    def for_controller(cls, controller: Any, levels: Any, arrays: Any) -> Programs | None:
        """The programs of ``controller``: with its compiled cascade ``levels``
        (:class:`~qpik.engine.levels.LevelsStep`) on daqp's C routines, on a robot packed as
        ``arrays`` (a DH or URDF tree chain, :func:`qpik.hotpath.robot_arrays`) whose
        ``tip_kinematics`` is its own forward pass (a subclass with its own kinematics methods
        has none); else ``None``."""
        settings = None if levels is None else levels.daqp_settings
        if settings is None or arrays is None:
            return None
        if getattr(controller.robot, "tip_kinematics", None) is None:
            return None
        return cls(controller, arrays, settings)

    @property
    def answered(self) -> int:
        """Steps answered by every program this controller made."""
        return self.dropped + sum(e[1].answered for e in self._entries if e[1] is not None)

    def reset(self) -> None:
        """Forget the programs' warm starts."""
        for entry in self._entries:
            if entry[1] is not None:
                entry[1].reset()

    def find(self, tasks: object) -> TaskProgram | None:
        """The program of ``tasks`` (module doc), or ``None`` (the general path's step)."""
        ctrl = self._controller
        if ctrl.limits is not self._limits:  # new limits: new programs
            self.dropped = self.answered
            self._entries.clear()
            self._limits = ctrl.limits
        for entry in self._entries:
            program = entry[1]
            if program is not None and program.matches(tasks):
                return program
        snap = snapshot(tasks)
        if snap is None:
            return None
        for entry in self._entries:
            try:
                if entry[1] is None and tasks == entry[0]:  # known to have no program
                    return None
            except Exception:  # an entry whose == does not give a truth value
                continue
        found = program_specs(ctrl.n, snap)
        if found is not None:
            key = signature(*found)
            for entry in self._entries:
                program = entry[1]
                if program is not None and program.signature == key:
                    program.rebind(snap, found[0])
                    entry[0] = snap
                    return program
        program = None
        if found is not None and self._builds < MAX_BUILDS and _kernel() is not None:
            self._builds += 1
            program = TaskProgram(ctrl, snap, *found, self._arrays, self._settings)
        if len(self._entries) >= MAX_PROGRAMS:
            old = self._entries.pop(0)
            self.dropped += 0 if old[1] is None else old[1].answered
        self._entries.append([snap, program])
        return program


def _kernel() -> Any:
    """:func:`qpik.compiled.tasks_kernels.tasks_daqp` (compiled on first use; ``None``: not
    here)."""
    from ..compiled.tasks_kernels import tasks_daqp

    return tasks_daqp()
