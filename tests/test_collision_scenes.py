"""The safety experiment, short: qpik keeps the margin on seeded random scenes (the full run is
``python -m experiments.collision_scenes``)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("coal")
pytest.importorskip("pinocchio")

from experiments import collision_scenes


def test_qpik_keeps_the_margin_on_random_scenes() -> None:
    tallies = collision_scenes.run(scenes=4, seconds=0.4, seed=3, mink=False)
    t = tallies["qpik"]
    assert t.scenes == 4 and t.steps == 4 * 400
    assert t.deep_steps == 0 and t.worst_mm <= collision_scenes.TOL_MM
    assert t.box == 0 and t.nan == 0
    assert t.contact_end == 0 and t.deep_pinched == 0
    assert tallies["_moving"] >= 1  # the seeds draw moving obstacles too
    assert "| steps |" in collision_scenes.table(tallies)


def test_scenes_are_checkpointed_and_resume_with_the_same_tallies(tmp_path) -> None:
    """Two scenes (the example arm, then the Panda) saved as they finish; a rerun loads them
    (their files are unchanged) and merges the same tallies."""
    first = collision_scenes.run(2, 0.05, seed=5, mink=False, checkpoint=tmp_path)
    files = sorted(p.name for p in tmp_path.glob("*.pkl"))
    assert len(files) == 2
    stamps = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.pkl")}
    again = collision_scenes.run(2, 0.05, seed=5, mink=False, checkpoint=tmp_path)
    assert {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.pkl")} == stamps
    assert again["qpik"] == first["qpik"] and first["qpik"].steps == 2 * 50
    pool, _ = collision_scenes._pool(5)
    assert [a.robot.name for a in pool][1].lower().startswith("panda")


def test_the_scenes_that_lose_the_margin_are_listed_by_arm() -> None:
    """The listing under the table: per method, the count by arm and by obstacles, and the
    scene indices in order (three made-up scenes, two arms)."""
    deep = [(3, "panda", True, True), (8, "arm7", False, False), (11, "panda", False, False)]
    tallies = {"_deep": {"qpik": deep, "mink": []}}
    (line,) = collision_scenes.deep_lines(tallies)
    assert line.startswith("qpik: 3 scenes with a step > 1 mm inside d_min")
    assert "arm7 1, panda 2; 1 with moving obstacles, 2 static; 1 pinched" in line
    assert line.endswith(": 3 (pinched), 8, 11")


def test_separation_speed_is_the_best_common_separation_inside_v_max() -> None:
    """On distances linear in ``q`` and ``t`` (``d_i = d0_i + g_i·q + r_i t``) the answer is
    known: one near pair separates at most at ``Σ_j |g_ij| v_max,j + r_i``; two pairs with
    opposite ``g`` closing at ``w`` each can do no better than ``−w`` (pinched); a pair
    farther than ``d_min + 3 mm`` is not asked; with none near, ``inf``."""
    d_min = collision_scenes.D_MIN
    v_max = np.array([1.0, 2.0])

    def linear(d0, g, r):
        d0, g, r = np.asarray(d0), np.asarray(g), np.asarray(r)
        return lambda q, t: d0 + g @ q + r * t

    one = linear([d_min, 0.5], [[0.3, -0.4], [5.0, 5.0]], [-0.1, -3.0])
    s = collision_scenes.separation_speed(one, np.zeros(2), 0.0, v_max)
    assert s == pytest.approx(0.3 * 1.0 + 0.4 * 2.0 - 0.1, abs=1e-6)
    pinch = linear([d_min + 1e-3, d_min - 2e-3], [[0.7, 0.2], [-0.7, -0.2]], [-0.05, -0.05])
    s = collision_scenes.separation_speed(pinch, np.zeros(2), 0.0, v_max)
    assert s == pytest.approx(-0.05, abs=1e-6)
    far = linear([d_min + 0.01], [[1.0, 0.0]], [-1.0])
    assert collision_scenes.separation_speed(far, np.zeros(2), 0.0, v_max) == np.inf


def test_a_trace_names_the_scene_and_reports_the_margin() -> None:
    """``--trace``: the scene's first line; a short scene the margin holds on says so."""
    lines = collision_scenes.trace_scene(0, seconds=0.05, seed=3)
    assert lines[0].startswith("scene 0: ")
    assert lines[-1] == "no step more than 1 mm inside d_min"


def test_speed_lines_count_the_scenes_by_their_fastest_obstacle() -> None:
    """Obstacles stand still or move at 5–20 cm/s (module doc): each scene's fastest speed is
    0 or in [0.05, 0.2]; the counts grow with the speed and reach every scene at 0.2 m/s."""
    speeds = [collision_scenes.fastest_obstacle(i, seed=3) for i in range(4)]
    assert all(s == 0.0 or 0.05 <= s <= 0.2 for s in speeds)
    lines = collision_scenes.speed_lines(list(range(4)), [2], 2.0, 3)
    counts = [int(line.rsplit(": ", 1)[1]) for line in lines[1:-1]]
    assert counts == sorted(counts) and counts[-1] == 4
    assert counts[0] == sum(1 for s in speeds if s == 0.0)
    assert lines[-1] == f"scene 2: fastest obstacle {speeds[2]:.3f} m/s"
