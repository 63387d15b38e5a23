"""Checkpointed task lists: results land on disk one by one, a failure says how to resume, and a
resumed run (on the same or another backend) gives the uninterrupted run's results."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path
from typing import Any

import pytest

from experiments import monte_carlo
from experiments.checkpoint import RunInterrupted, TaskStore, task_key
from experiments.common import checkpoint_dir, parallel


def _square(i: int, calls: str, fail: str) -> int:
    """``i²``; records the call in ``calls``; raises (``fail`` holds ``raise i``) or kills its
    process (``exit i``) while the file ``fail`` says so."""
    Path(calls, f"{i}-{os.getpid()}-{os.urandom(4).hex()}").touch()
    order = Path(fail).read_text().split() if Path(fail).exists() else []
    if order == ["raise", str(i)]:
        raise ValueError(f"task {i} refused")
    if order == ["exit", str(i)]:
        os._exit(3)
    return i * i


def _tasks(tmp: Path, n: int) -> tuple[list[Any], Path, Path]:
    calls, fail = tmp / "calls", tmp / "fail"
    calls.mkdir()
    return [(_square, (i, str(calls), str(fail))) for i in range(n)], calls, fail


def _ran(calls: Path) -> list[int]:
    return sorted(int(p.name.split("-")[0]) for p in calls.iterdir())


@pytest.mark.parametrize(
    ("backend", "jobs", "how"),
    [("sequential", 1, "raise"), ("loky", 2, "raise"), ("loky", 2, "exit")],
)
def test_a_failed_task_keeps_the_finished_ones_and_a_rerun_runs_only_the_rest(
    tmp_path: Path, backend: str, jobs: int, how: str
) -> None:
    tasks, calls, fail = _tasks(tmp_path, 6)
    store = tmp_path / "store"
    fail.write_text(f"{how} 3")
    with pytest.raises(RunInterrupted) as info:
        parallel(tasks, jobs, backend, checkpoint=store)
    message = str(info.value)
    assert "\n" not in message
    assert "rerun the same command with the same --out to resume" in message
    assert str(store) in message
    saved = {p.stem for p in store.glob("*.pkl")}
    keys = [task_key(f, a) for f, a in tasks]
    assert keys[3] not in saved
    if backend == "sequential":  # in order: exactly the tasks before the failed one
        assert saved == set(keys[:3])
        assert message.startswith("3 of 6 tasks not finished (3 saved")
    first = _ran(calls)
    shutil.rmtree(calls)
    calls.mkdir()
    fail.unlink()
    assert parallel(tasks, jobs, backend, checkpoint=store) == [i * i for i in range(6)]
    # only the tasks without a saved result ran again, each once
    assert _ran(calls) == sorted(i for i in range(6) if keys[i] not in saved)
    assert 3 in _ran(calls) and 3 in first
    shutil.rmtree(calls)
    calls.mkdir()
    assert parallel(tasks, jobs, backend, checkpoint=store) == [i * i for i in range(6)]
    assert _ran(calls) == []  # everything done: nothing runs


def test_a_checkpoint_of_other_code_is_discarded(tmp_path: Path, monkeypatch: Any) -> None:
    tasks, calls, _fail = _tasks(tmp_path, 2)
    store = tmp_path / "store"
    parallel(tasks, 1, "sequential", checkpoint=store)
    (store / "manifest.json").write_text('{"code": "0000"}\n')
    shutil.rmtree(calls)
    calls.mkdir()
    assert parallel(tasks, 1, "sequential", checkpoint=store) == [0, 1]
    assert _ran(calls) == [0, 1]  # both ran again
    # an unreadable result file is run again too
    store_ = TaskStore(store)
    store_.path(task_key(*tasks[0])).write_bytes(b"not a pickle")
    shutil.rmtree(calls)
    calls.mkdir()
    assert parallel(tasks, 1, "sequential", checkpoint=store) == [0, 1]
    assert _ran(calls) == [0]


def test_dask_keeps_every_finished_task_when_one_raises(tmp_path: Path) -> None:
    from dask.distributed import Client, LocalCluster

    tasks, _calls, fail = _tasks(tmp_path, 5)
    store = tmp_path / "store"
    fail.write_text("raise 0")  # the first task fails; the cluster still finishes the others
    with LocalCluster(n_workers=1, threads_per_worker=1) as cluster, Client(cluster):
        with pytest.raises(RunInterrupted, match=r"^1 of 5 tasks not finished \(4 saved"):
            parallel(tasks, 2, "dask", checkpoint=store)
        fail.unlink()
        assert parallel(tasks, 2, "dask", checkpoint=store) == [i * i for i in range(5)]


def _numbers(result: dict[str, Any]) -> list[dict[str, Any]]:
    return [{k: v for k, v in run.items() if k != "wall_time"} for run in result["runs"]]


def test_monte_carlo_resumed_on_dask_equals_the_uninterrupted_loky_run(tmp_path: Path) -> None:
    """The seeded Monte Carlo, run whole on loky, then half its task files removed and resumed
    on a local dask cluster: the same runs, and only the removed tasks ran."""
    from dask.distributed import Client, LocalCluster

    settings: dict[str, Any] = {"n": 2, "methods": ("paper", "lm"), "jobs": 2}
    whole = monte_carlo.run(tmp_path / "a", True, backend="loky", **settings)
    store = checkpoint_dir(tmp_path / "a", "monte_carlo")
    files = sorted(store.glob("*.pkl"))
    assert len(files) == 4  # 2 homes x 2 methods, one file each
    shutil.copytree(store, checkpoint_dir(tmp_path / "b", "monte_carlo"))
    kept = sorted(checkpoint_dir(tmp_path / "b", "monte_carlo").glob("*.pkl"))
    for p in kept[::2]:
        p.unlink()
    stamps = {p.name: p.stat().st_mtime_ns for p in kept[1::2]}
    with LocalCluster(n_workers=1, threads_per_worker=1) as cluster, Client(cluster):
        resumed = monte_carlo.run(tmp_path / "b", True, backend="dask", **settings)
    # the same floating-point operations: equal, not merely close (the wall times aside)
    assert _numbers(resumed) == _numbers(whole)
    # the kept results were loaded, not recomputed: their files are untouched, and they carry
    # the first run's wall times
    assert {p.name: p.stat().st_mtime_ns for p in kept[1::2]} == stamps
    same = [
        a["wall_time"] == b["wall_time"]
        for a, b in zip(resumed["runs"], whole["runs"], strict=True)
    ]
    assert sum(same) == 2  # the two loaded runs; the two recomputed ones were timed anew


def test_dask_keeps_the_finished_tasks_when_a_worker_dies(tmp_path: Path) -> None:
    import dask
    from dask.distributed import Client, LocalCluster

    tasks, _calls, fail = _tasks(tmp_path, 4)
    store = tmp_path / "store"
    fail.write_text("exit 1")  # task 1 kills its worker process; the nanny restarts it
    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 0}),
        LocalCluster(n_workers=1, threads_per_worker=1) as cluster,
        Client(cluster),
    ):
        with pytest.raises(RunInterrupted, match="KilledWorker") as info:
            parallel(tasks, 1, "dask", checkpoint=store)
        # the worker's death also fails the tasks the scheduler had queued on it
        counts = re.match(r"(\d) of 4 tasks not finished \((\d) saved", str(info.value))
        assert counts is not None and int(counts[1]) + int(counts[2]) == 4
        saved = {p.stem for p in store.glob("*.pkl")}
        assert len(saved) == int(counts[2]) >= 1 and task_key(*tasks[1]) not in saved
        fail.unlink()
        assert parallel(tasks, 1, "dask", checkpoint=store) == [0, 1, 4, 9]
