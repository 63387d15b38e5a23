"""Pooled tables count the runs that took a fallback and report them apart from the line moves.

Homes 4 and 6 of the seeded Monte Carlo (seed 7) and home 5 of the paper arm's random homes of
the timing benchmark (seed 12) have a line that is infeasible within the position limits
(``qpik.motion.line.line_joint_path(...).feasible`` is False): the cold start moves in joint
space instead, far from the line.
"""

from __future__ import annotations

import numpy as np
import pytest

from experiments import monte_carlo, timing_vs_toppra
from qpik.motion.line import line_joint_path
from qpik.robots import paper_arm
from qpik.sim.report import fallback_note


def _mc_home(k: int) -> list[float]:
    rng = np.random.default_rng(monte_carlo.SEED)
    return rng.uniform(-monte_carlo.HOME_RANGE, monte_carlo.HOME_RANGE, (8, 5))[k].tolist()


@pytest.fixture(scope="module")
def mc_runs() -> list[dict]:
    return [monte_carlo.one_run(_mc_home(k), "qpik", 0.1, 3.0) for k in (0, 4)]


def test_the_infeasible_home_is_the_joint_space_fallback(mc_runs: list[dict]) -> None:
    line, infeasible = mc_runs
    robot, start = paper_arm(), np.array(timing_vs_toppra.PAPER_START)
    assert line_joint_path(robot, np.array(_mc_home(0)), start).feasible
    assert not line_joint_path(robot, np.array(_mc_home(4)), start).feasible
    assert line["fallback"] == [] and "joint_space" in infeasible["fallback"]
    # the fallback does not follow the line: its deviation is what the pooled max would show
    assert infeasible["line_deviation"] > 10 * line["line_deviation"]


def test_monte_carlo_summary_and_table_count_and_split_the_fallbacks(mc_runs: list[dict]) -> None:
    s = monte_carlo.summarise(mc_runs)["qpik"]
    line, took = mc_runs
    assert s["runs"] == 2 and s["fallback_runs"] == 1
    assert s["fallback_kinds"]["joint_space"] == 1
    assert s["line_moves"]["runs"] == 1 and s["with_fallback"]["runs"] == 1
    assert s["line_moves"]["line_deviation"]["max"] == line["line_deviation"]
    assert s["with_fallback"]["line_deviation"]["max"] == took["line_deviation"]
    assert s["line_deviation"]["max"] == took["line_deviation"]  # the pooled figure
    table = monte_carlo.table_markdown({"qpik": s})
    rows = [r for r in table.splitlines() if r.startswith("| qpik")]
    assert len(rows) == 2
    assert rows[0].startswith("| qpik (line moves) | 100% (1 runs) | 1 of 2 (1 joint-space")
    assert rows[1].startswith("| qpik, runs with a fallback | ")
    assert f"{line['line_deviation'] * 1e3:.3g}" in rows[0]
    assert f"{took['line_deviation'] * 1e3:.3g}" in rows[1]
    note = fallback_note({"qpik": s, "lm": {"skipped": "x"}})
    assert "qpik 1 of 2" in note and "lm" not in note


def test_timing_reports_the_fallback_moves_apart() -> None:
    robot = paper_arm()
    homes = timing_vs_toppra.homes(robot, 20, np.random.default_rng(timing_vs_toppra.SEED))
    start = np.array(timing_vs_toppra.PAPER_START)
    fallback = timing_vs_toppra.one_case(robot, homes[5], start)
    assert not fallback["feasible"]
    assert fallback["executed"]["fallback"] == "joint_space_min_jerk"
    default = timing_vs_toppra.one_case(robot, homes[0], start)
    assert default["feasible"] and default["executed"]["fallback"] == ""
    summary = timing_vs_toppra.summarise([default, fallback])
    assert summary["feasible"] == 1 and summary["cases"] == 2
    assert summary["executed"]["cases"] == 1 and summary["executed_fallback"]["cases"] == 1
    dev = fallback["executed"]["line_deviation_m"]
    assert summary["executed_fallback"]["line_deviation_max_m"] == dev
    assert summary["executed"]["line_deviation_max_m"] < dev
    table = timing_vs_toppra.table_markdown({"paper_arm": summary})
    synced = int(np.isfinite(fallback["executed"]["sync_s"]))
    assert f"| paper_arm, use_jerk off, joint-space fallback | {synced} / 1 synchronised |" in table
    assert "| paper_arm, use_jerk off, line moves | " in table
