"""The collision examples run, keep the 1 cm margin and reach their targets."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_collision_table_example() -> None:
    closest, error = _load("collision_table").main(seconds=3.0)
    assert closest >= 0.01 - 1e-4  # d_min, to first order of one 1 ms step
    assert error <= 1e-3  # the target behind the pole is reached


def test_two_arms_example() -> None:
    closest, errors = _load("two_arms").main(seconds=3.0)
    assert closest >= 0.01 - 1e-4
    assert max(errors) <= 5e-3


def test_readme_collision_snippet_runs_and_reaches() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("### Collision avoidance") :]
    start = section.index("```python\n") + 10
    code = section[start : section.index("\n```", start)]
    assert len(code.splitlines()) <= 15
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    import numpy as np

    arm, q, target, limit = scope["arm"], scope["q"], scope["target"], scope["limit"]
    assert np.linalg.norm(arm.pose(q)[:3, 3] - target[:3, 3]) <= 1e-3
    assert limit.min_distance(q) >= limit.d_min - 1e-4
