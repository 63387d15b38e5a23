"""Progress of long runs: lines and heartbeats without a terminal, a bar on one, nothing quiet."""

from __future__ import annotations

import io
import re
import time

import pytest

from qpik.commands import progress
from qpik.commands.progress import Progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_lines_and_heartbeat_without_a_terminal() -> None:
    out = io.StringIO()
    with Progress("job", 2, stream=out, heartbeat=0.05) as p:
        p.start("first")
        progress.tasks(3, 8)  # reaches the innermost active progress
        time.sleep(0.4)
        p.end("first")
        p.start("second")
        p.end("second", "skipped")
    lines = out.getvalue().splitlines()
    assert lines[0] == "job: first started (1/2)"
    beats = [x for x in lines if "running for" in x]
    assert beats and all(
        re.fullmatch(r"job: first running for \d+\.\d s, 3/8 tasks", x) for x in beats
    )
    # at most one heartbeat per interval: 0.4 s at 0.05 s allows no more than 8
    assert len(beats) <= 8
    assert re.fullmatch(r"job: first done in \d+\.\d s \(1/2, \d+\.\d s in all\)", lines[-3])
    assert lines[-2] == "job: second started (2/2)"
    assert lines[-1].startswith("job: second skipped in ")


def test_no_heartbeat_before_its_interval() -> None:
    out = io.StringIO()
    with Progress("job", 1, stream=out, heartbeat=30.0) as p:
        p.start("only")
        time.sleep(0.2)
        p.end("only")
    assert len(out.getvalue().splitlines()) == 2


def test_quiet_writes_nothing() -> None:
    for stream in (io.StringIO(), Terminal()):
        with Progress("job", 1, stream=stream, quiet=True, heartbeat=0.01) as p:
            p.start("only")
            time.sleep(0.1)
            p.end("only")
        assert stream.getvalue() == ""


def test_a_terminal_gets_a_bar_and_no_lines() -> None:
    pytest.importorskip("tqdm")
    term = Terminal()
    with Progress("job", 2, stream=term, heartbeat=0.01) as p:
        p.start("first")
        time.sleep(0.1)
        p.end("first")
    text = term.getvalue()
    assert "started" not in text and "running for" not in text
    assert "job" in text and "1/2" in text  # tqdm's bar: "job:  50%|... | 1/2"
    term = Terminal()
    with Progress("job", 2, stream=term, bar=False) as p:  # items draw their own bars
        p.start("first")
        p.end("first")
    assert term.getvalue() == ""
