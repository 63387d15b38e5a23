"""The animated GIF of a run, checked as a person sees it: its frames, their size, the arm moving.

The pixels of the arm are found by its colour (matplotlib's ``tab:blue``), of the target by
``tab:red``; the arm must be drawn in every frame and be somewhere else at the end of the run
than at its start (the log's joints moved 0.3 rad and more).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
Image = pytest.importorskip("PIL.Image")

from qpik.cli import main  # noqa: E402
from qpik.commands.run import _animation_paths  # noqa: E402
from qpik.errors import InvalidInputError  # noqa: E402
from qpik.sim.scenario import load_scenario  # noqa: E402
from qpik.sim.simulate import simulate  # noqa: E402
from qpik.viz.animate import animate_log, frame_indices  # noqa: E402

ARM = np.array([31, 119, 180])  # tab:blue [0-255]
TARGET = np.array([214, 39, 40])  # tab:red [0-255]
CLOSE = 40.0  # RGB distance still counted as the colour (GIF palette, antialiasing) [0-255]


@pytest.fixture(scope="module")
def run() -> tuple[object, object]:
    scenario = load_scenario().replace(tracking={"duration": 0.2})
    return simulate(scenario), scenario.build_robot()


def _frames(path: Path) -> list[np.ndarray]:
    out = []
    with Image.open(path) as im:
        for i in range(im.n_frames):
            im.seek(i)
            out.append(np.asarray(im.convert("RGB"), dtype=float))
    return out


def _mask(frame: np.ndarray, colour: np.ndarray) -> np.ndarray:
    return np.linalg.norm(frame - colour, axis=2) < CLOSE


def test_frame_indices_are_real_time_capped_and_end_on_the_last_sample() -> None:
    # 1001 samples at 1 ms, 20 frames/s: one frame every 50 samples, 0 .. 1000
    np.testing.assert_array_equal(frame_indices(1001, 1e-3, 20.0, 100), np.arange(0, 1001, 50))
    capped = frame_indices(10001, 1e-3, 20.0, 40)  # 201 real-time frames, capped at 40
    assert capped.size == 40 and capped[0] == 0 and capped[-1] == 10000
    assert frame_indices(1030, 1e-3, 20.0, 100)[-1] == 1029  # the last sample is shown


def test_the_gif_shows_the_arm_moving_to_the_target(run: tuple, tmp_path: Path) -> None:
    log, robot = run
    path = animate_log(log, robot, tmp_path / "run.gif", fps=20.0, max_frames=30, dpi=80)
    frames = _frames(path)
    # the log has N + 1 samples at 1 ms (the ~0.72 s move, 0.2 s of tracking); 20 frames/s is
    # every 50th sample, plus the last one, within the cap of 30
    n = log.q_act.shape[0]
    assert len(frames) == len(range(0, n, 50)) + (1 if (n - 1) % 50 else 0)
    assert frames[0].shape == (5 * 80, 6 * 80, 3)  # (height, width) = size x dpi [px]
    arms = [_mask(f, ARM) for f in frames]
    assert min(int(m.sum()) for m in arms) > 200  # the links are drawn in every frame [px]
    assert all(_mask(f, TARGET).sum() > 20 for f in frames)  # and the target
    moved = np.logical_xor(arms[0], arms[-1]).sum()
    assert moved > 0.3 * arms[0].sum()  # the arm is elsewhere at the end
    # consecutive frames of the cold start differ too: the motion is continuous, not a jump
    cold = [i for i, k in enumerate(frame_indices(n, log.dt, 20.0, 30)) if k < log.handover_index]
    assert len(cold) > 10
    assert all(np.logical_xor(arms[i], arms[i + 1]).any() for i in cold[:-1])


def test_bad_animation_paths_fail_before_anything_is_drawn(run: tuple, tmp_path: Path) -> None:
    log, robot = run
    with pytest.raises(InvalidInputError, match=r"\.gif"):
        animate_log(log, robot, tmp_path / "run.png")
    with pytest.raises(InvalidInputError, match="does not exist"):
        animate_log(log, robot, tmp_path / "missing" / "run.gif")
    with pytest.raises(InvalidInputError, match="fps"):
        animate_log(log, robot, tmp_path / "run.gif", fps=0.0)
    assert list(tmp_path.iterdir()) == []


def test_several_methods_get_one_gif_each(tmp_path: Path) -> None:
    paths = _animation_paths(str(tmp_path / "m.gif"), ["qpik", "lm"])
    assert paths == {"qpik": tmp_path / "m_qpik.gif", "lm": tmp_path / "m_lm.gif"}
    assert _animation_paths(None, ["qpik"]) == {}


def test_qpik_run_animate_writes_the_gif(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    config = tmp_path / "short.toml"
    config.write_text("[tracking]\nduration = 0.1\n")
    gif = tmp_path / "run.gif"
    assert main(["run", "--config", str(config), "--animate", str(gif), "--quiet"]) == 0
    assert f"animation (qpik): {gif}" in capsys.readouterr().out
    with Image.open(gif) as im:
        assert im.n_frames >= 10 and im.size == (480, 400)
    assert main(["run", "--animate", str(tmp_path / "no" / "x.gif")]) == 2
    assert "does not exist" in capsys.readouterr().err
