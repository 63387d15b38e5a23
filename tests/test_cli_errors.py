"""User errors on the command line: exit code 2, one line on stderr naming what is wrong, no
traceback, nothing on stdout. Every case fails during validation, before anything runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from qpik.cli import main

ROBOT = '[robot]\nname = "paper_arm"\n'

# (scenario TOML, fragments the one-line message must contain)
BAD_CONFIGS = {
    "malformed": ("[controller\ndamping = 0.01\n", ["malformed TOML", "line 1"]),
    "wrong_type": ('[controller]\ndamping = "abc"\n', ["controller.damping='abc'", "number"]),
    "unknown_key": (
        "[controller]\ndampng = 0.01\n",
        ["controller.dampng: unknown key", "valid keys are", "'damping'", "'solver'"],
    ),
    "unknown_top_key": ("sed = 1\n", ["sed: unknown key", "'seed'", "'controller'"]),
    "negative_limit": (
        ROBOT + "[robot.limits]\nv_max = -1.0\n",
        ["v_max", "finite and > 0", "-1.0"],
    ),
    "nan_limit": (ROBOT + "[robot.limits]\na_max = nan\n", ["a_max", "NaN", "finite and > 0"]),
    "nan_controller_limit": (
        "[controller.limits]\nv_max = nan\n",
        ["controller.limits.v_max=nan", "finite and > 0"],
    ),
    "inverted_limits": (
        ROBOT + "[robot.limits]\nq_min = 1.0\nq_max = -1.0\n",
        ["q_min must be <= q_max", "joint 0"],
    ),
    "negative_duration": (
        "[tracking]\nduration = -1.0\n",
        ["tracking.duration=-1.0", "greater than 0"],
    ),
    "nan_gain": ("[tracking]\ngain = nan\n", ["tracking.gain=nan", "must be finite", "[0, inf)"]),
    "unknown_solver": (
        '[controller]\nsolver = "gurobi"\n',
        ["'gurobi' is not installed", "installed solvers", "daqp"],
    ),
    "unknown_method": ('method = "magic"\n', ["method='magic'", "choose one of", "qpik"]),
    "bad_priority": ('[controller]\npriority = "lexico"\n', ["'weighted' or 'strict'"]),
    "q_home_length": ("[cold_start]\nq_home = [0.1, 0.2]\n", ["cold_start.q_home", "5 entries"]),
    "unreachable_trajectory": (
        "[trajectory]\nstart = [0.5, 0.0, 0.0]\n",
        ["beyond its reach", "unreachable"],
    ),
    "unknown_robot": ('[robot]\nname = "r2d2"\n', ["r2d2", "not a built-in arm", "paper_arm"]),
    "bool_dt": ("[controller]\ndt = true\n", ["controller.dt=True", "must be a number"]),
    "string_dt": ('[controller]\ndt = "0.001"\n', ["controller.dt='0.001'", "must be a number"]),
    "string_flag": ('[controller]\nuse_jerk = "off"\n', ["use_jerk='off'", "true or false"]),
    "string_seed": ('seed = "1"\n', ["seed='1'", "must be an integer"]),
    "tiny_dt": ("[controller]\ndt = 1e-200\n", ["controller.dt=1e-200", "[1e-05, 1]"]),
    "tiny_a_max": (
        ROBOT + "[robot.limits]\na_max = 1e-310\n",
        ["a_max=1e-310", "[0.0001, 1e+09] rad/s²"],
    ),
    "infinite_position_limits": (
        ROBOT + "[robot.limits]\nq_min = inf\nq_max = inf\n",
        ["q_min", "or -inf (with q_max = +inf) for a continuous joint"],
    ),
    "huge_dh_length": (
        "[robot]\ndh = [[1e160, 0.1, 0.0], [0.0, 0.1, 0.0]]\n[robot.limits]\nq_min = -1.0\n"
        "q_max = 1.0\nv_max = 1.0\na_max = 10.0\n",
        ["DH row 0: d=1e+160 m is out of range", "|d| <= 100 m"],
    ),
    "infinite_window_skip": ("[metrics]\nwindow_skip = inf\n", ["metrics.window_skip=inf"]),
    "inverted_controller_limits": (
        "[controller.limits]\nq_min = 1.0\nq_max = -1.0\n",
        ["controller.limits: q_min must be <= q_max", "joint 0"],
    ),
    "q_home_outside": (
        "[cold_start]\nq_home = [9.0, 0.5, 0.5, 0.5, 0.5]\n",
        ["cold_start.q_home[0]=9.0 rad is outside", "[-3.14159"],
    ),
}


def _check_one_line_error(
    rc: int, out: str, err: str, fragments: list[str], command: str = "run"
) -> None:
    lines = err.strip().splitlines()
    assert rc == 2, (rc, err)
    assert out == "", out
    assert len(lines) == 1, err
    assert lines[0].startswith(f"qpik {command}: error: "), err
    assert "Traceback" not in err
    assert "np.float64" not in err  # numbers print plainly
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
def test_bad_config_is_one_line_exit_2(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, fragments = BAD_CONFIGS[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    rc = main(["run", "--config", str(path), "--quiet"])
    out, err = capsys.readouterr()
    _check_one_line_error(rc, out, err, fragments)


def test_missing_config_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", "--config", str(tmp_path / "nope.toml"), "--quiet"])
    out, err = capsys.readouterr()
    _check_one_line_error(rc, out, err, ["nope.toml", "does not exist"])


def test_unknown_method_flag(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", "--method", "magic", "--quiet"])
    out, err = capsys.readouterr()
    _check_one_line_error(rc, out, err, ["method='magic'", "choose one of"])


def test_argparse_errors_exit_2_without_traceback(capsys: pytest.CaptureFixture[str]) -> None:
    """argparse's own errors print its usage line and one error line (its convention)."""
    with pytest.raises(SystemExit) as info:
        main(["run", "--no-such-option"])
    _out, err = capsys.readouterr()
    assert info.value.code == 2
    assert "Traceback" not in err and "unrecognized arguments: --no-such-option" in err
    assert len(err.strip().splitlines()) <= 2


@pytest.mark.parametrize("case", ["malformed", "unknown_solver"])
def test_console_entry_point_prints_no_traceback(case: str, tmp_path: Path) -> None:
    """The same through a real process (``python -m qpik.cli``, what the console script runs)."""
    text, fragments = BAD_CONFIGS[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "qpik.cli", "run", "--config", str(path), "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    _check_one_line_error(proc.returncode, proc.stdout, proc.stderr, fragments)


def test_non_utf8_config_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(
        "[controller]\ndamping = 0.01  # λ, \u00e9t\u00e9\n".encode("latin-1", "replace")
    )
    rc = main(["run", "--config", str(path), "--quiet"])
    out, err = capsys.readouterr()
    _check_one_line_error(rc, out, err, ["latin1.toml: not UTF-8", "byte 0x"])


@pytest.mark.parametrize(("which", "fragment"), [("dir", "is a directory"), ("null", "device")])
def test_config_that_is_not_a_regular_file_says_what_it_is(
    which: str, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = str(tmp_path) if which == "dir" else "/dev/null"
    rc = main(["run", "--config", path, "--quiet"])
    out, err = capsys.readouterr()
    _check_one_line_error(rc, out, err, [path, fragment, "not a regular file"])
    assert "does not exist" not in err


@pytest.mark.parametrize(
    ("where", "fragment"), [("file", "is an existing file"), ("under", "a file")]
)
def test_reproduce_out_on_or_under_a_file_is_one_line(
    where: str, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "taken"
    blocker.write_text("not a folder")
    out_dir = blocker if where == "file" else blocker / "results"
    rc = main(["reproduce", "--out", str(out_dir), "--only", "claims", "--quiet", "--jobs", "1"])
    out, err = capsys.readouterr()
    _check_one_line_error(rc, out, err, [str(out_dir), fragment, "not a directory"], "reproduce")
    assert blocker.read_text() == "not a folder"  # nothing written


def test_solver_options_the_solver_rejects_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "opts.toml"
    path.write_text('[controller]\nsolver = "daqp"\nsolver_options = {eps_prox = "x"}\n')
    rc = main(["run", "--config", str(path), "--quiet"])
    out, err = capsys.readouterr()
    _check_one_line_error(rc, out, err, ["controller.solver_options", "eps_prox", "daqp"])


def test_any_qpik_error_prints_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from qpik.commands.registry import COMMANDS
    from qpik.errors import SolverError

    def fail(_args: object) -> int:
        raise SolverError("first line\nsecond line\n  third")

    text, add, _run = COMMANDS["run"]
    monkeypatch.setitem(COMMANDS, "run", (text, add, fail))
    rc = main(["run", "--quiet"])
    out, err = capsys.readouterr()
    _check_one_line_error(rc, out, err, ["first line second line third"])
