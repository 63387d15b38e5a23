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
