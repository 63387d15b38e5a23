"""The README's collision snippet runs, keeps the 1 cm margin and reaches its target (the
examples themselves run in ``tests/test_examples.py``)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_collision_snippet_runs_and_reaches() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Collision avoidance") :]
    start = section.index("```python\n") + 10
    code = section[start : section.index("\n```", start)]
    assert len(code.splitlines()) <= 15
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    import numpy as np

    arm, q, target, limit = scope["arm"], scope["q"], scope["target"], scope["limit"]
    assert np.linalg.norm(arm.pose(q)[:3, 3] - target[:3, 3]) <= 1e-3
    assert limit.min_distance(q) >= limit.d_min - 1e-4
