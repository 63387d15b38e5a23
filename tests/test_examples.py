"""Every program in ``examples/`` runs headless (quick mode) and prints a result that holds.

Each example runs in a fresh interpreter with ``QPIK_EXAMPLE_QUICK=1`` (shorter loops), from a
temporary folder, and its ``label: value`` lines are checked against bounds that follow from
what the example does (the limits it runs under, the tolerance of the move, the geometry of
the constraint), not from its own earlier output. An example without a check here fails.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
EPS = 1e-9  # relative slack of a ratio to its limit [1]
TOLERANCE_MM = 0.1  # ε of the cold start, the paper's 0.1 mm [mm]
NO_STALL = 0.1  # [s]: 5/K at K = 50 1/s, five time constants of the feedback
MAX_LINES = 60


class Output:
    """The ``label: value`` lines an example printed."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.lines = dict(re.findall(r"^([^:\n]+): (.+)$", text, re.MULTILINE))

    def __getitem__(self, label: str) -> str:
        assert label in self.lines, (label, self.text)
        return self.lines[label]

    def number(self, label: str) -> float:
        match = re.match(r"-?[0-9.]+(e[-+][0-9]+)?", self[label])
        assert match, (label, self[label])
        return float(match.group(0))


def _strict_levels(out: Output, _: Path) -> None:
    # level 1 (position) is served exactly; the posture of level 2 conflicts with it and gives
    # way (its residual stays large), and no joint goes faster than its limit
    assert out.number("level 1 residual") < 1e-6
    assert out.number("level 2 residual") > 0.1  # [rad/s]
    assert out.number("position error") < 0.1  # [mm]
    assert out.number("peak speed / v_max") <= 1.0 + EPS
    assert out["status"] in ("optimal", "bound_limited")


def _linear_limit(out: Output, _: Path) -> None:
    # the target is 20 mm above the ceiling: the tool ends on the plane, never above it (the
    # row is first order; a 0.1 µm second-order overshoot is the bound), under the target
    assert out.number("highest over the ceiling") <= 1e-7  # [m]
    assert -1e-4 <= out.number("height below the ceiling") < TOLERANCE_MM  # [mm]
    assert out.number("error in the plane") < TOLERANCE_MM  # [mm]


def _cold_start_loop(out: Output, _: Path) -> None:
    assert out["status"] == "converged"
    assert out.number("line deviation") < TOLERANCE_MM
    assert out.number("peak speed / v_max") <= 1.0 + EPS
    assert out.number("peak acceleration / a_max") <= 1.0 + EPS
    assert out.number("final tracking error") < TOLERANCE_MM


def _mujoco_cold_start(out: Output, _: Path) -> None:
    # the servo lags the command by its ~5 ms time constant; with the example's lower jerk
    # limit the move synchronises before the handover and within 0.1 mm of the line on the
    # physics plant, and the servo's first-order transient never overshoots v_max = 1 rad/s
    assert out["status"] == "converged"
    planned = out.number("planned duration")
    assert out.number("sync time") <= out.number("handover") <= planned + NO_STALL
    assert out.number("line deviation") < TOLERANCE_MM
    assert out.number("peak joint speed") <= 1.0


def _batch_ik(out: Output, _: Path) -> None:
    # every target is the tip of a reachable configuration: every arm gets there
    assert out.number("max final error") < TOLERANCE_MM
    assert out.number("arms within 0.1 mm") == 100.0


def _custom_task(out: Output, _: Path) -> None:
    # the user's one-row task is met; the posture below it cannot stay at q_home (the height
    # changed by 20 mm, which needs the joints to move)
    assert out.number("height error") < 0.01  # [mm]
    assert out.number("posture error") > 1e-3  # [rad]
    assert out["status"] in ("optimal", "bound_limited")


def _toml_scenario(out: Output, _: Path) -> None:
    for noise in ("0", "0.5"):
        name = f"noise {noise} mm"
        assert out.number(f"{name} samples over limits") == 0
        assert out.number(f"{name} tracking RMS") < TOLERANCE_MM
        assert out.number(f"{name} line deviation") < 2 * TOLERANCE_MM
        assert 0.0 < out.number(f"{name} handover") < 2.0  # [s], the 51 mm move


def _animate_run(out: Output, folder: Path) -> None:
    from PIL import Image, ImageChops

    gif = folder / out["wrote"]
    with Image.open(gif) as im:
        assert im.n_frames == out.number("frames") >= 10
        im.seek(0)
        first = im.convert("RGB")
        im.seek(im.n_frames - 1)
        last = im.convert("RGB")
    assert ImageChops.difference(first, last).getbbox() is not None  # the arm moved


def _live_view(out: Output, _: Path) -> None:
    assert out["view"].startswith("http://localhost:")
    assert out["phase"] in ("handover", "tracking")
    assert out.number("final error") < TOLERANCE_MM


def _urdf_pose_tracking(out: Output, _: Path) -> None:
    # with the feed-forward the tool stays within one cycle's target motion (R W dt = 0.063 mm,
    # SPIN dt = 2e-4 rad) of the moving pose; feedback alone would lag R W / K = 3.1 mm
    radius, rate, spin, dt = 0.04, np.pi / 2, 0.2, 1e-3  # the example's m, rad/s, rad/s, s
    assert out.number("max position error") < radius * rate * dt * 1e3  # [mm]
    assert out.number("max orientation error") < spin * dt  # [rad]
    assert out.number("peak speed / v_max") <= 1.0 + EPS
    assert out["status"] in ("optimal", "bound_limited")


D_MIN_MM = 10.0  # the collision examples' d_min [mm], held to first order of a 1 ms step
STEP_MM = 0.1  # [mm]


def _collision_table(out: Output, _: Path) -> None:
    assert out.number("closest approach") >= D_MIN_MM - STEP_MM
    assert out.number("final error") <= 1.0  # [mm]: the target behind the pole is reached


def _two_arms(out: Output, _: Path) -> None:
    assert out.number("closest approach") >= D_MIN_MM - STEP_MM
    assert out.number("worst final error") <= 5.0  # [mm]: both arms reach their targets


CHECKS: dict[str, Callable[[Output, Path], None]] = {
    "collision_table": _collision_table,
    "two_arms": _two_arms,
    "animate_run": _animate_run,
    "batch_ik": _batch_ik,
    "cold_start_loop": _cold_start_loop,
    "custom_task": _custom_task,
    "linear_limit": _linear_limit,
    "live_view": _live_view,
    "mujoco_cold_start": _mujoco_cold_start,
    "strict_levels": _strict_levels,
    "toml_scenario": _toml_scenario,
    "urdf_pose_tracking": _urdf_pose_tracking,
}
#: optional modules an example needs (the test skips, naming it, when it is missing)
NEEDS = {
    "mujoco_cold_start": "mujoco",
    "animate_run": "matplotlib",
    "live_view": "viser",
}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_there_are_at_least_eight_short_examples() -> None:
    assert len(EXAMPLES) >= 8
    long = {p.name: n for p in EXAMPLES if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs_and_prints_a_result_that_holds(path: Path, tmp_path: Path) -> None:
    assert path.stem in CHECKS, f"examples/{path.name} has no check in {__file__}"
    if path.stem in NEEDS:
        pytest.importorskip(NEEDS[path.stem])
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "QPIK_EXAMPLE_QUICK": "1",
        "QPIK_EXAMPLE_OUT": "motion.gif",
        "QPIK_VIEW_PORT": str(_free_port()),
        "MPLBACKEND": "Agg",
    }
    run = subprocess.run(
        [sys.executable, str(path)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    CHECKS[path.stem](Output(run.stdout), tmp_path)


def test_qpik_viz_loads_on_first_use() -> None:
    code = (
        "import sys, qpik\n"
        "assert 'qpik.viz' not in sys.modules and 'matplotlib' not in sys.modules\n"
        "assert callable(qpik.viz.live) and callable(qpik.viz.animate_log)\n"
        "assert 'viser' not in sys.modules  # the extra is imported when a view starts\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=120)
