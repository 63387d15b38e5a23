"""``tests/typed_usage.py`` (the README's examples as a typed program, checked by ``mypy``) also
runs: a script that type-checks but fails when run would teach the wrong API."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent / "typed_usage.py"


def test_the_typed_usage_script_runs(capsys: pytest.CaptureFixture[str]) -> None:
    runpy.run_path(str(SCRIPT), run_name="__main__")
    out = [line for line in capsys.readouterr().out.splitlines() if ": " in line]  # the labels
    assert [line.split(":")[0] for line in out] == [
        "URDF pose + posture, final q",
        "shipped URDF arm and default controller",
        "u form, closed-form speed [rad/s]",
        "other tasks, final q",
        "cold start phase after 0.3 s",
    ]
    assert out[1].endswith("example_arm7 7 0.001")  # the shipped arm and default.toml's dt [s]
