"""Every experiment script imports (a moved module breaks a script that no other test runs)."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

SCRIPTS = sorted(
    p.stem
    for p in (Path(__file__).resolve().parents[1] / "experiments").glob("*.py")
    if p.stem != "__init__"
)


@pytest.mark.parametrize("name", SCRIPTS)
def test_experiment_script_imports(name: str) -> None:
    module = importlib.import_module(f"experiments.{name}")
    assert module.__doc__, f"experiments/{name}.py has no module docstring"
