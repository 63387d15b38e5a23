"""A plant wrapper that keeps what the plant reports after every step (tests and figures)."""

from __future__ import annotations

from typing import Any

import numpy as np


class RecordingPlant:
    """Forwards the :class:`~qpik.sim.plant.Plant` protocol to ``plant`` and keeps, per step,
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
