"""The safety experiment, short: qpik keeps the margin on seeded random scenes (the full run is
``python -m experiments.collision_scenes``)."""

from __future__ import annotations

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
    assert t.contact_end == 0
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
    tallies = {"_deep": {"qpik": [(3, "panda", True), (8, "arm7", False), (11, "panda", False)],
                         "mink": []}}  # fmt: skip
    (line,) = collision_scenes.deep_lines(tallies)
    assert line.startswith("qpik: 3 scenes with a step > 1 mm inside d_min")
    assert "arm7 1, panda 2; 1 with moving obstacles, 2 static" in line
    assert line.endswith(": 3, 8, 11")


def test_a_trace_names_the_scene_and_reports_the_margin() -> None:
    """``--trace``: the scene's first line; a short scene the margin holds on says so."""
    lines = collision_scenes.trace_scene(0, seconds=0.05, seed=3)
    assert lines[0].startswith("scene 0: ")
    assert lines[-1] == "no step more than 1 mm inside d_min"
