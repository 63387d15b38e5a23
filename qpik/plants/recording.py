"""A plant wrapper that keeps what the plant reports after every step (tests and figures)."""

from __future__ import annotations

import dataclasses
import functools
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    from ..scenario import Scenario
    from ..simlog import SimLog


class RecordingPlant:
    """Forwards the :class:`~qpik.plant.Plant` protocol to ``plant`` and keeps, per step,
    the actual ``q`` [rad] and, when the plant measures it, ``qvel`` [rad/s].

    Rows are samples ``k = 0..N`` (``reset`` starts a new record): ``q`` (N+1, n),
    ``qvel`` (N+1, n) (the wrapped plant's ``qvel``; NaN if it has none).
    """

    def __init__(self, plant: Any) -> None:
        self.plant = plant
        self.dt = float(plant.dt)
        self._q: list[np.ndarray] = []
        self._qvel: list[np.ndarray] = []
        self._sample()  # the plant's current state is sample 0

    def _sample(self) -> None:
        self._q.append(self.plant.q)
        qvel = getattr(self.plant, "qvel", None)
        self._qvel.append(np.full(self._q[-1].shape, np.nan) if qvel is None else qvel)

    def reset(self, q0: np.ndarray) -> None:
        self.plant.reset(q0)
        self._q, self._qvel = [], []
        self._sample()

    def step(self, v: np.ndarray) -> np.ndarray:
        q = self.plant.step(v)
        self._sample()
        return q

    def measure(self, rng: np.random.Generator | None) -> np.ndarray:
        return self.plant.measure(rng)

    @property
    def q(self) -> np.ndarray:
        return self.plant.q

    def ee_position(self) -> np.ndarray:
        return self.plant.ee_position()

    @property
    def samples_q(self) -> np.ndarray:
        """Actual joint positions (N+1, n) [rad]."""
        return np.array(self._q)

    @property
    def samples_qvel(self) -> np.ndarray:
        """Measured joint velocities (N+1, n) [rad/s]."""
        return np.array(self._qvel)

    def qvel_differences(self) -> np.ndarray:
        """Finite-difference acceleration of the measured velocity, ``Δqvel/dt`` (N, n)
        [rad/s²]."""
        return np.diff(self.samples_qvel, axis=0) / self.dt


def simulate_recorded(
    scenario: Scenario, method: str | None = None
) -> tuple[SimLog, RecordingPlant]:
    """:func:`qpik.simulate.simulate` that also returns the plant's per-step record (e.g. the
    MuJoCo plant's measured ``qvel``, which the log does not hold).

    Raises
    ------
    ConfigError
        Unknown method or invalid scenario.
    """
    from ..simulate import Setup, method_registry

    name = scenario.method if method is None else method
    registry = method_registry()
    if name not in registry:
        known = sorted(registry)
        raise ConfigError(f"method={name!r} is not a known method; choose one of {known}")
    base = Setup.from_scenario(scenario)
    setup = _recording_setup()(**{f.name: getattr(base, f.name) for f in dataclasses.fields(Setup)})
    log = registry[name](setup, None)
    return log, setup.records[-1]


@functools.cache
def _recording_setup() -> Any:
    from ..simulate import Setup

    @dataclasses.dataclass(frozen=True)
    class RecordingSetup(Setup):
        """A :class:`~qpik.simulate.Setup` whose loops wrap their plant in a recorder."""

        records: list[RecordingPlant] = dataclasses.field(default_factory=list)

        def new_loop(self, progress: Any = None) -> Any:
            loop = super().new_loop(progress)
            loop.plant = RecordingPlant(loop.plant)  # reset already done: sample 0 = q_home
            self.records.append(loop.plant)
            return loop

    return RecordingSetup
