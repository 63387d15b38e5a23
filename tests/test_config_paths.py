"""Every way of making a configuration fails the same way: one :class:`ConfigError` line.

The constructor, ``from_dict``, ``from_toml``, ``model_validate``, ``model_validate_json`` and
:func:`qpik.config.validate_model` of the controller config and of every scenario table.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from pydantic import ValidationError

from qpik import ConfigError, ControllerConfig
from qpik.config import LimitsOverride, StrictModel, validate_model
from qpik.sim.scenario import (
    ColdStartConfig,
    MetricsConfig,
    PlantConfig,
    Scenario,
    TrackingConfig,
    TrajectoryConfig,
)


def _error(make: Any) -> str:
    """The message of the :class:`ConfigError` that ``make()`` raises (never pydantic's)."""
    with pytest.raises(ConfigError) as info:
        make()
    assert not isinstance(info.value, ValidationError)
    assert isinstance(info.value, ValueError)  # compatible with code catching ValueError
    message = str(info.value)
    assert "\n" not in message
    return message


def _value(v: Any) -> str:
    """A TOML value: JSON's scalars are TOML's; a dict is an inline table."""
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    return json.dumps(v)


def _toml(tmp_path: Path, table: str, data: dict[str, Any]) -> Path:
    body = "\n".join(f"{k} = {_value(v)}" for k, v in data.items())
    path = tmp_path / "c.toml"
    path.write_text(f"[{table}]\n{body}\n")
    return path


CONTROLLER_PATHS = {
    "constructor": lambda d, p: ControllerConfig(**d),
    "from_dict": lambda d, p: ControllerConfig.from_dict(d),
    "from_toml": lambda d, p: ControllerConfig.from_toml(
        _toml(p, "controller", d), table="controller"
    ),
    "model_validate": lambda d, p: ControllerConfig.model_validate(d),
    "model_validate_json": lambda d, p: ControllerConfig.model_validate_json(json.dumps(d)),
    "validate_model": lambda d, p: validate_model(ControllerConfig, d, "controller"),
}


@pytest.mark.parametrize("path", sorted(CONTROLLER_PATHS))
@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (
            {"dt": 1000},
            "controller.dt=1000: Input should be less than or equal to 1 (valid: [1e-05, 1] s)",
        ),
        ({"dampng": 0.1}, "controller.dampng: unknown key; valid keys are ['damping', "),
        ({"solver": 3}, "controller.solver=3: must be a string"),
        ({"use_jerk": "off"}, "controller.use_jerk='off': must be true or false"),
        ({"limits": {"v_max": -1.0}}, "controller.limits.v_max=-1.0: must be finite and > 0"),
    ],
)
def test_every_controller_config_path_raises_the_same_one_line_config_error(
    path: str, data: dict[str, Any], expected: str, tmp_path: Path
) -> None:
    message = _error(lambda: CONTROLLER_PATHS[path](data, tmp_path))
    assert message.startswith(expected)
    assert message == _error(lambda: ControllerConfig.from_dict(data))  # the documented form


def test_a_valid_config_is_the_same_by_every_path(tmp_path: Path) -> None:
    data = {"dt": 0.002, "damping": 0.05, "solver": "osqp", "limits": {"v_max": 2.0}}
    made = {name: make(data, tmp_path) for name, make in CONTROLLER_PATHS.items()}
    assert all(c == made["from_dict"] for c in made.values())
    assert made["constructor"].dt == 0.002 and made["constructor"].limits.v_max == 2.0


#: each table of a scenario with one invalid field, and the start of its message
TABLES = [
    (TrajectoryConfig, {"period": 0.0}, "trajectory.period=0.0: Input should be greater than 0"),
    (TrajectoryConfig, {"kind": "pose_hold"}, "trajectory="),
    (PlantConfig, {"lag": -1.0}, "plant.lag=-1.0: Input should be greater than or equal to 0"),
    (PlantConfig, {"kind": "rigid"}, "plant.kind='rigid': Input should be 'kinematic' or 'mujoco'"),
    (TrackingConfig, {"duration": 0}, "tracking.duration=0: Input should be greater than 0"),
    (ColdStartConfig, {"max_iterations": 1.0}, "cold_start.max_iterations=1.0: must be an integer"),
    (MetricsConfig, {"sync_tolerance": 2.0}, "metrics.sync_tolerance=2.0: Input should be less"),
    (LimitsOverride, {"a_max": True}, "limits.a_max=True: must be a number or a list of numbers"),
    (Scenario, {"seed": -1}, "scenario.seed=-1: Input should be greater than or equal to 0"),
    (Scenario, {"controller": {"dt": 5}}, "scenario.controller.dt=5: Input should be less than"),
    (Scenario, {"plant": {"substeps": 0}}, "scenario.plant.substeps=0: Input should be greater"),
]


@pytest.mark.parametrize(("model", "data", "expected"), TABLES)
def test_every_scenario_table_raises_config_error_by_every_path(
    model: type[StrictModel], data: dict[str, Any], expected: str
) -> None:
    messages = [
        _error(lambda: model(**data)),
        _error(lambda: model.model_validate(data)),
        _error(lambda: model.model_validate_json(json.dumps(data))),
        _error(lambda: validate_model(model, data, model.table)),
    ]
    # a nested table's error is reported once, at its path (not "scenario.controller={...}:
    # controller.dt=5: ..."): the start of the message checks that
    assert messages[0].startswith(expected), messages[0]
    assert len(set(messages)) == 1, messages


def test_scenario_from_dict_and_from_toml_raise_config_error(tmp_path: Path) -> None:
    message = _error(lambda: Scenario.from_dict({"tracking": {"gain": -1.0}}))
    assert message.startswith("scenario.tracking.gain=-1.0: Input should be greater than or equal")
    path = tmp_path / "s.toml"
    path.write_text("[tracking]\ngain = -1.0\n")
    assert _error(lambda: Scenario.from_toml(path)).startswith("s.toml.tracking.gain=-1.0: ")


def test_errors_after_an_error_are_still_config_errors() -> None:
    """The nesting guard is reset after a failure (a second failure is converted too)."""
    for _ in range(2):
        _error(lambda: Scenario(controller={"dt": 5}))
        _error(lambda: ControllerConfig(dt=-1))
    assert ControllerConfig(dt=0.01).dt == 0.01  # and a valid one still builds
