"""A whole run that also keeps the plant's per-step record (tests and figures)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from .log import SimLog
from .plants.recording import RecordingPlant
from .scenario import Scenario
from .simulate import OWN_METHODS, ClosedLoop, Method, Setup, find_method


@dataclasses.dataclass(frozen=True)
class RecordingSetup(Setup):
    """A :class:`~qpik.sim.simulate.Setup` whose loops wrap their plant in a recorder."""

    records: list[RecordingPlant] = dataclasses.field(default_factory=list)

    def new_loop(self, progress: Any = None) -> ClosedLoop:
        """The loop of :meth:`Setup.new_loop`, its plant wrapped in a :class:`RecordingPlant`."""
        loop = super().new_loop(progress)
        loop.plant = RecordingPlant(loop.plant)  # reset already done: sample 0 = q_home
        self.records.append(loop.plant)
        return loop


def simulate_recorded(
    scenario: Scenario,
    method: str | None = None,
    *,
    methods: Mapping[str, Method] = OWN_METHODS,
) -> tuple[SimLog, RecordingPlant]:
    """:func:`qpik.sim.simulate.simulate` that also returns the plant's per-step record (e.g.
    the MuJoCo plant's measured ``qvel``, which the log does not hold).

    Raises
    ------
    ConfigError
        Unknown method or invalid scenario.
    """
    run = find_method(scenario.method if method is None else method, methods)
    base = Setup.from_scenario(scenario)
    setup = RecordingSetup(**{f.name: getattr(base, f.name) for f in dataclasses.fields(Setup)})
    log = run(setup, None)
    return log, setup.records[-1]
