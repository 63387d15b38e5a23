"""``--help`` lists the valid names of every option that takes one and states every default;
``qpik:NAME`` names a shipped file on the command line; ``qpik info`` lists the shipped files."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from qpik._resources import data_dir, resolve_shipped
from qpik.cli import build_parser, main
from qpik.commands.methods import available_methods
from qpik.errors import ConfigError
from qpik.robots import BUILTIN
from qpik.sim.scenario import load_scenario

#: the subcommands checked here (``reproduce`` has its own help tests)
COMMANDS = ("bench", "info", "run")
SCENARIOS = [
    "qpik:default.toml",
    "qpik:example_arm.toml",
    "qpik:mujoco.toml",
    "qpik:urdf_pose.toml",
]


def _help(command: str, capsys: pytest.CaptureFixture[str]) -> str:
    """The ``qpik COMMAND --help`` text, whitespace normalised (argparse wraps lines)."""
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def _options(command: str) -> list[argparse.Action]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return [a for a in sub.choices[command]._actions if a.option_strings and a.dest != "help"]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_with_a_value_states_its_default(command: str) -> None:
    valued = [a for a in _options(command) if a.nargs != 0]
    assert valued  # each of these commands has some
    for action in valued:
        assert "default" in (action.help or ""), action.option_strings


def test_run_help_lists_the_methods_and_the_shipped_scenarios(
    capsys: pytest.CaptureFixture[str],
) -> None:
    text = _help("run", capsys)
    listed = text.split("'all' runs every method: ", 1)[1].split(" --json", 1)[0]
    assert listed.split(", ") == available_methods()
    assert {"qpik", "lm", "quintic", "mink", "paper"} <= set(available_methods())
    for name in SCENARIOS:
        assert name in text, name
    assert "default: qpik:default.toml" in text
    assert "default: the config's method" in text


def test_bench_and_info_help_state_defaults_and_names(capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        "--out DIR output folder of bench_step.json and bench_step.md (default: results/bench)"
        in (_help("bench", capsys))
    )
    text = _help("info", capsys)
    assert (
        "--robot NAME show one built-in arm only: panda, paper_arm, ur5 (default: every arm)"
        in text
    )
    assert sorted(BUILTIN) == ["panda", "paper_arm", "ur5"]


def test_info_lists_the_shipped_scenarios_and_robot_files(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    shipped = sorted(p.name for p in data_dir().iterdir())
    assert shipped == [
        "default.toml",
        "example_arm.toml",
        "example_arm.xml",
        "example_arm7.urdf",
        "mujoco.toml",
        "urdf_pose.toml",
    ]
    listed = [line.split()[0] for line in out.splitlines() if line.startswith("    qpik:")]
    assert sorted(listed) == sorted(f"qpik:{n}" for n in shipped)
    assert "qpik:mujoco.toml  qpik on a MuJoCo-simulated paper arm: the default scenario" in out


def test_a_shipped_scenario_by_name_is_the_packaged_file_from_any_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # outside the checkout: no qpik/data here
    by_name = load_scenario("qpik:urdf_pose.toml")
    by_path = load_scenario(data_dir() / "urdf_pose.toml")
    assert by_name == by_path and by_name.robot["urdf"] == "qpik:example_arm7.urdf"
    robot = by_name.build_robot()  # [robot] urdf = "qpik:..." resolves too
    assert robot.n == 7


@pytest.mark.parametrize(
    ("argv", "field", "listed"),
    [
        (["run", "--config", "qpik:nope.toml", "--quiet"], "config='qpik:nope.toml'", SCENARIOS),
        (["run", "--config", "qpik:", "--quiet"], "config='qpik:'", SCENARIOS),
        (
            ["run", "--config", "qpik:../pyproject.toml"],
            "config='qpik:../pyproject.toml'",
            SCENARIOS,
        ),
    ],
)
def test_an_unknown_shipped_name_is_one_line_listing_the_shipped_files(
    argv: list[str], field: str, listed: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1
    assert err.startswith(f"qpik run: error: {field}: qpik ships no file ")
    assert f"shipped scenarios: {listed}" in err


def test_shipped_names_of_each_kind_list_their_own_kind() -> None:
    with pytest.raises(
        ConfigError, match=r"urdf='qpik:arm\.urdf'.*shipped URDF: \['qpik:example_arm7\.urdf'\]"
    ):
        resolve_shipped("qpik:arm.urdf", field="urdf", suffix=".urdf", error=ConfigError)
    assert resolve_shipped("arm.urdf", field="urdf", suffix=".urdf", error=ConfigError) == Path(
        "arm.urdf"
    )  # a path is returned as given, for the caller to check


def test_run_json_names_the_config_as_given(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (data_dir() / "default.toml").read_text()
    assert "duration = 3.0" in text
    short = tmp_path / "short.toml"
    short.write_text(text.replace("duration = 3.0", "duration = 0.05"))
    assert main(["run", "--config", str(short), "--json", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["config"] == str(short)


def test_a_missing_file_named_like_a_shipped_one_points_to_qpik_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--config", "urdf_pose.toml", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err == (
        "qpik run: error: config file 'urdf_pose.toml' does not exist (qpik ships a "
        "urdf_pose.toml: give qpik:urdf_pose.toml)\n"
    )
    assert main(["run", "--config", "other.toml", "--quiet"]) == 2
    assert capsys.readouterr().err.endswith("config file 'other.toml' does not exist\n")
