"""``qpik run``: table and JSON output, user errors exit 2 with one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from qpik.cli import main
from qpik.sim.scenario import default_scenario_path, load_scenario

SHORT = """
method = "qpik"
seed = 3
[tracking]
duration = 0.1
[cold_start]
time_cap = 0.3
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "scenario.toml"
    p.write_text(text)
    return p


def test_packaged_default_config_is_valid() -> None:
    assert default_scenario_path().is_file()
    sc = load_scenario()
    assert sc.method == "qpik" and sc.cold_start.mode == "motion"
    assert sc.controller.dt == 1e-3 and sc.trajectory.period == 5.0
    assert sc.cold_start.q_home == [0.5] * 5


def test_json_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["run", "--config", str(write(tmp_path, SHORT)), "--json", "--quiet"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    (res,) = out["results"]
    assert res["method"] == "qpik"
    assert res["info"]["cold_start_status"] in ("converged", "time_capped")
    assert set(res["over_limits"]) >= {"velocity_commanded", "acceleration_actual"}


def test_table_output_for_several_methods(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = str(write(tmp_path, SHORT))
    assert main(["run", "--config", cfg, "--method", "paper", "--method", "lm", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "paper" in out and "lm" in out and "peak |q̇| cmd [rad/s]" in out
    assert "teleport" in out  # the paper's honest note


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[trajectory]\nperiod = 0.0\n", "trajectory.period"),
        ("[trajectory]\nstart = [0.3, 0.0, 0.0]\n", "unreachable"),
        ("[cold_start]\nq_home = [nan, 0.5, 0.5, 0.5, 0.5]\n", "q_home"),
        ("method = 'teleport'\n", "method='teleport'"),
        ("[plant\n", "malformed TOML"),
    ],
)
def test_user_errors_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, match: str
) -> None:
    code = main(["run", "--config", str(write(tmp_path, text)), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("qpik run: error:") and match in err
    assert err.count("\n") == 1


def test_missing_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--config", str(tmp_path / "nope.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_qpik_run_writes_a_line_per_method_without_a_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = write(tmp_path, SHORT)
    assert main(["run", "--config", str(config), "--method", "qpik", "--method", "paper"]) == 0
    err = [x for x in capsys.readouterr().err.splitlines() if x.startswith("qpik run: ")]
    assert len(err) == 4
    assert err[0] == "qpik run: qpik started (1/2)"
    assert err[1].startswith("qpik run: qpik done in ")
    assert err[2] == "qpik run: paper started (2/2)"
    assert err[3].startswith("qpik run: paper done in ")
    assert main(["run", "--config", str(config), "--quiet"]) == 0
    assert capsys.readouterr().err == ""
