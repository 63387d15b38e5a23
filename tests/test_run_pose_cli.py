"""``qpik run`` on the shipped pose scenario (the 7-DOF URDF example arm, ``urdf_pose.toml``)."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import qpik
from qpik.cli import main
from qpik.sim.scenario import load_scenario

POSE_CONFIG = Path(str(resources.files("qpik") / "data" / "urdf_pose.toml"))


def short(tmp_path: Path) -> Path:
    """The shipped pose scenario with a 0.1 s hold."""
    text = POSE_CONFIG.read_text().replace("duration = 0.5 ", "duration = 0.1 ")
    assert "duration = 0.1 " in text
    p = tmp_path / "pose.toml"
    p.write_text(text)
    return p


def test_the_shipped_pose_scenario_is_a_reachable_move_of_the_urdf_arm() -> None:
    sc = load_scenario(POSE_CONFIG)
    robot = sc.build_robot()
    assert isinstance(robot, qpik.robots.UrdfRobot) and robot.n == 7
    x0 = robot.pose(sc.home(robot))
    target = sc.trajectory.pose()
    dist = np.linalg.norm(target[:3, 3] - x0[:3, 3])
    turn = np.linalg.norm(Rotation.from_matrix(target[:3, :3] @ x0[:3, :3].T).as_rotvec())
    assert 0.1 <= dist <= 0.2 and np.deg2rad(20.0) <= turn <= np.deg2rad(40.0)


def test_qpik_run_moves_the_urdf_arm_to_the_pose_and_reports_the_orientation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["run", "--config", str(short(tmp_path)), "--json", "--quiet"])
    assert code == 0
    (res,) = json.loads(capsys.readouterr().out)["results"]
    assert res["method"] == "qpik"
    assert res["info"]["cold_start_status"] == "converged"
    assert res["info"]["final_orientation_error"] <= 1e-3  # [rad], ε_R
    assert all(c == 0 for c in res["over_limits"].values()), res["over_limits"]
    assert res["sync_time"] is not None
    # the table prints the orientation beside the metrics
    assert main(["run", "--config", str(short(tmp_path)), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "final orientation error" in out and "peak |q̇| cmd [rad/s]" in out


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("rotvec = [-0.276, 1.600, -0.397]", "", "trajectory.rotvec is required"),
        ('kind = "pose_hold"', "", "trajectory.rotvec is used only"),
        ("rotvec = [-0.276, 1.600, -0.397]", "rotvec = [0.1, 0.2]", "trajectory.rotvec"),
        ('mode = "motion"', 'mode = "static"', "cold_start.mode='static'"),
    ],
)
def test_a_bad_pose_table_exits_2_with_one_line_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], old: str, new: str, match: str
) -> None:
    p = short(tmp_path)
    assert old in p.read_text()
    p.write_text(p.read_text().replace(old, new))
    assert main(["run", "--config", str(p), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("qpik run: error:") and match in err and err.count("\n") == 1


def test_a_baseline_refuses_a_pose_scenario_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["run", "--config", str(short(tmp_path)), "--method", "lm", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "method='lm'" in err and "pose" in err and err.count("\n") == 1
