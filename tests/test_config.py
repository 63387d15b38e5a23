"""ControllerConfig validation and loading."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import qpik
from qpik import ConfigError, ControllerConfig


def test_defaults_are_documented_values() -> None:
    cfg = ControllerConfig()
    assert cfg.damping == 0.01 and cfg.dt == 1e-3 and cfg.solver == "daqp"
    assert cfg.priority == "weighted"


def test_from_toml_with_limits_override(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text(
        '[controller]\ndamping = 0.002\nsolver = "osqp"\npriority = "strict"\n'
        "[controller.limits]\nv_max = 0.5\n"
    )
    cfg = ControllerConfig.from_toml(path, table="controller")
    assert cfg.damping == 0.002 and cfg.solver == "osqp" and cfg.priority == "strict"
    ctrl = qpik.QPController(qpik.robots.paper_arm(), cfg)
    np.testing.assert_array_equal(ctrl.limits.v_max, np.full(5, 0.5))


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ({"damping": -1.0}, "controller.damping=-1.0"),
        ({"dt": 0.0}, "controller.dt=0.0"),
        ({"dt": float("nan")}, "controller.dt=nan"),
        ({"nullspace_gain": "big"}, "controller.nullspace_gain='big'"),
        ({"priority": "lexico"}, "'weighted' or 'strict'"),
        ({"limits": {"v_max": -2.0}}, "controller.limits.v_max=-2.0: must be finite and > 0"),
        ({"dt": 2.0}, "controller.dt=2.0: Input should be less than or equal to 1"),
        ({"damping": 1e300}, "controller.damping=1e+300"),
        ({"limits": {"a_max": float("nan")}}, "controller.limits.a_max=nan"),
    ],
)
def test_invalid_values_name_field_and_range(data: dict, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        ControllerConfig.from_dict(data)
    assert fragment in str(info.value)


def test_unknown_key_lists_valid_keys() -> None:
    with pytest.raises(ConfigError, match="dampng: unknown key; valid keys are") as info:
        ControllerConfig.from_dict({"dampng": 0.1})
    assert "'damping'" in str(info.value) and "'solver'" in str(info.value)
    with pytest.raises(ConfigError, match=r"limits.vmax: unknown key.*'v_max'"):
        ControllerConfig.from_dict({"limits": {"vmax": 1.0}})


def test_malformed_toml_names_file_and_position(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[controller\ndamping = 0.01\n")
    with pytest.raises(ConfigError, match=r"bad.toml: malformed TOML.*line 1"):
        ControllerConfig.from_toml(path)
    with pytest.raises(ConfigError, match="does not exist"):
        ControllerConfig.from_toml(tmp_path / "missing.toml")


def test_limits_override_of_wrong_length_fails_at_construction() -> None:
    cfg = ControllerConfig.from_dict({"limits": {"v_max": [1.0, 1.0]}})
    with pytest.raises(qpik.LimitsError, match=r"v_max must be a scalar or have shape \(5,\)"):
        qpik.QPController(qpik.robots.paper_arm(), cfg)


def test_from_toml_of_non_utf8_or_a_directory_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "cp1252.toml"
    path.write_bytes(b"[controller]\ndamping = 0.01  # \xe9\n")
    with pytest.raises(
        ConfigError, match=r"cp1252.toml: not UTF-8 .*byte 0xe9 at offset 31 \(line 2\)"
    ):
        ControllerConfig.from_toml(path, table="controller")
    with pytest.raises(ConfigError, match="is a directory, not a regular file"):
        ControllerConfig.from_toml(tmp_path)


def test_inverted_limits_override_names_its_table() -> None:
    cfg = ControllerConfig.from_dict({"limits": {"q_min": 1.0, "q_max": -1.0}})
    with pytest.raises(qpik.LimitsError, match=r"^controller.limits: q_min must be <= q_max"):
        qpik.QPController(qpik.robots.paper_arm(), cfg)
