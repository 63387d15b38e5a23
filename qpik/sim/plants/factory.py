"""The plant a scenario's ``[plant]`` table asks for: ``kind = "kinematic"`` or ``"mujoco"``."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from ...errors import ConfigError, QPIKError
from ...robots.mjcf import MissingDependencyError
from ..plant import KinematicPlant, Plant
from .mujoco import MujocoPlant

if TYPE_CHECKING:  # pragma: no cover
    from ..scenario import PlantConfig


def _kinematic(config: PlantConfig, robot: Any, dt: float) -> Plant:
    return KinematicPlant(robot, dt, lag=config.lag, noise_std=config.noise_std)


def _mujoco(config: PlantConfig, robot: Any, dt: float) -> Plant:
    if config.lag <= 0.0:
        raise ConfigError(
            f"plant.lag={config.lag!r} s must be > 0 with plant.kind = 'mujoco': it is the "
            "time constant of the servos qpik designs (and of the estimator's model)"
        )
    try:
        return MujocoPlant(
            robot,
            dt,
            config.substeps,
            config.actuator,
            noise_std=config.noise_std,
            gravity=config.gravity,
            gravity_compensation=config.gravity_compensation,
            servo_time_constant=config.lag,
        )
    except MissingDependencyError:
        raise
    except QPIKError as exc:
        raise ConfigError(f"plant: {exc}") from exc


#: plant builders by ``[plant] kind``: ``(config, robot, dt [s]) -> Plant``
PLANTS: dict[str, Callable[[Any, Any, float], Plant]] = {
    "kinematic": _kinematic,
    "mujoco": _mujoco,
}


def make_plant(config: PlantConfig, robot: Any, dt: float) -> Plant:
    """The plant of ``config`` for ``robot`` (a DHChain or MujocoRobot) at period ``dt`` [s].

    Raises
    ------
    ConfigError
        Unknown ``kind`` or invalid MuJoCo options (naming the field).
    MissingDependencyError
        ``kind = "mujoco"`` without the ``qpik[mujoco]`` extra.
    """
    if config.kind not in PLANTS:
        raise ConfigError(f"plant.kind={config.kind!r} is not one of {sorted(PLANTS)}")
    return PLANTS[config.kind](config, robot, dt)
