r"""Planning in bounded pieces, over control cycles (``docs/design.md`` §12).

A plan (the IK continuation along the line, its time-optimal timing, a fallback's IK) is
written as a generator, a *plan in steps* (:data:`PlanSteps`): before each piece of work it
yields the cost of that piece in work units, does it when resumed, and finally returns the
result (``StopIteration.value``). The units:

* one forward kinematics pass and the small solve of an IK iteration: :data:`KINEMATICS`;
* one stage of the timing (a pass over its grid, or a batch of path samples of at most
  :data:`BATCH` points): :data:`GRID_STAGE`.

:func:`drain` runs a plan to its end in one call (the blocking form). :class:`Planning` runs it
over cycles: each :meth:`Planning.advance` does pieces while their summed cost stays within
``budget`` units (at least one piece per call, so a plan always progresses; a piece never costs
more than :data:`GRID_STAGE`) and, when ``time_budget`` is set, starts no piece whose expected
time (an average of the recent pieces of its cost, in CPU time) would pass that much wall
time. So the work of one call is bounded by ``max(budget, GRID_STAGE)`` units whatever the
plan; the wall bound is what a real-time loop sets.
"""

from __future__ import annotations

import math
import time
from collections.abc import Generator
from typing import Generic, TypeVar

T = TypeVar("T")

#: a plan in steps: yields the cost [units] of its next piece, returns its result
PlanSteps = Generator[int, None, T]

#: cost of one forward kinematics pass and its IK update [units]
KINEMATICS = 1
#: cost of one timing stage over the grid, or one batch of path samples [units] (on the paper
#: arm and the Panda a stage takes about as long as 16 IK iterations, ~0.4 ms)
GRID_STAGE = 16
#: most path samples a timing stage evaluates in one piece [1]
BATCH = 256
#: weight of a new sample in the expected time of a piece [1]
LEARNING = 0.2


def drain(steps: PlanSteps[T]) -> T:
    """Run ``steps`` to its end; its result."""
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value


class Planning(Generic[T]):
    """A plan in steps, advanced by a bounded amount of work per control cycle.

    Parameters
    ----------
    steps : generator
        The plan (:data:`PlanSteps`).
    budget : int
        Work units per :meth:`advance` [units] (at least one piece is done per call).
    time_budget : float or None
        Wall time per :meth:`advance` after which no further piece starts [s] (None: work
        units only).

    Attributes
    ----------
    result : object or None
        The plan's result once :attr:`done`.
    done : bool
    work : int
        Work units spent so far [units].
    calls : int
        :meth:`advance` calls so far.
    wall_time : float
        Wall time spent in :meth:`advance` so far [s].
    last_work : int
        Units spent by the last :meth:`advance` [units].
    unit_time : dict
        Per piece cost [units]: the expected CPU time per unit of such a piece [s] (an
        average over the recent pieces).
    """

    def __init__(self, steps: PlanSteps[T], budget: int, time_budget: float | None) -> None:
        self._steps = steps
        self.budget = int(budget)
        self.time_budget = time_budget
        self.result: T | None = None
        self.done = False
        self.work = 0
        self.calls = 0
        self.wall_time = 0.0
        self.last_work = 0
        self.unit_time: dict[int, float] = {}
        self._pending = self._next()

    def _learn(self, cost: int, cpu: float) -> None:
        """Update the expected CPU time per unit of pieces of ``cost`` (an average over the
        recent pieces, weight :data:`LEARNING`; a sample is capped at twice the wall budget so
        that a first-use compilation does not stall the plan)."""
        cap = 2.0 * self.time_budget if self.time_budget is not None else math.inf
        sample = min(cpu, cap) / cost
        old = self.unit_time.get(cost)
        self.unit_time[cost] = sample if old is None else old + LEARNING * (sample - old)

    def _next(self) -> int | None:
        """Resume the plan: the cost of its next piece, or None when it returned."""
        try:
            return int(next(self._steps))
        except StopIteration as end:
            self.result = end.value
            self.done = True
            return None

    def advance(self) -> float:
        """Do this cycle's share of the plan (class doc); the wall time it took [s].

        With ``time_budget``, a piece starts only if the time spent plus its expected time
        (:attr:`unit_time` of its cost) stays within the budget (the first piece of a call
        always runs).
        """
        t0 = time.perf_counter()
        spent = 0
        while self._pending is not None:
            cost = self._pending
            if spent > 0 and spent + cost > self.budget:
                break
            if spent > 0 and self.time_budget is not None:
                expected = cost * self.unit_time.get(cost, 0.0)
                if time.perf_counter() - t0 + expected > self.time_budget:
                    break
            c0 = time.thread_time()
            spent += cost
            self._pending = self._next()
            self._learn(cost, time.thread_time() - c0)
        elapsed = time.perf_counter() - t0
        self.work += spent
        self.last_work = spent
        self.calls += 1
        self.wall_time += elapsed
        return elapsed
