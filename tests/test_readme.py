"""The README's Python code blocks run as written, in order, in one namespace (a later block may
use the names of an earlier one, as a reader pasting them into one session would)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCK = re.compile(r"^```python\n(.*?)^```$", re.S | re.M)


def _blocks() -> list[str]:
    return BLOCK.findall(README.read_text(encoding="utf-8"))


def test_the_readme_has_python_blocks() -> None:
    assert len(_blocks()) >= 2


def test_readme_blocks_run_as_written() -> None:
    namespace: dict[str, object] = {"__name__": "readme"}
    for i, code in enumerate(_blocks()):
        exec(compile(code, f"README.md block {i}", "exec"), namespace)
        if i == 0:  # the library example: the tool ran the moving circle
            robot, q, target = namespace["robot"], namespace["q"], namespace["target"]
            error = np.linalg.norm(robot.pose(q)[:3, 3] - target[:3, 3])  # type: ignore[attr-defined]
            assert error < 1e-3, error  # [m]: about one cycle of lag, 0.16 m/s x 1 ms
