"""Checkpointed task lists: each finished task's result is on disk as it lands, reruns resume.

:func:`experiments.common.parallel` with ``checkpoint=DIR`` keeps one file per task under
``DIR`` (``DIR/<key>.pkl``, written atomically: a temporary file, then ``os.replace``). A
task's key is the SHA-256 of its function's qualified name and its pickled arguments, so the
same task list (the same seed, counts and settings) maps to the same files, and a changed
setting is a different task. ``DIR/manifest.json`` records a fingerprint of the code
(:func:`code_fingerprint`: the Python sources of ``qpik``, ``experiments`` and ``baselines``);
a checkpoint written by other code is discarded, not merged, so resumed results are always those
of the code that runs.

On a rerun the tasks whose file exists are loaded instead of run; the merged list is in task
order, the same list an uninterrupted run returns (each task seeds its own generators). When a
task raises or a worker dies, the results finished so far (on the cluster backends also those
that finish after the failure) are already saved, and :class:`RunInterrupted` says in one line
how many, where, what failed and how to resume.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
import tempfile
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path
from typing import Any

from qpik.errors import QPIKError

Task = tuple[Callable[..., Any], tuple[Any, ...]]

#: packages whose sources make up the code fingerprint
PACKAGES = ("qpik", "experiments", "baselines")


class RunInterrupted(QPIKError, RuntimeError):
    """A checkpointed run stopped on a failed task; the finished tasks are on disk."""


@cache
def code_fingerprint() -> str:
    """SHA-256 (16 hex digits) of every ``.py`` file of :data:`PACKAGES`, by relative path."""
    import importlib

    digest = hashlib.sha256()
    for name in PACKAGES:
        try:
            mod = importlib.import_module(name)
        except ImportError:
            continue
        root = Path(mod.__file__ or "").parent
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root.parent)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def task_key(f: Callable[..., Any], args: tuple[Any, ...]) -> str:
    """The file name stem of one task: SHA-256 of ``module.qualname`` and the pickled args."""
    name = f"{f.__module__}.{getattr(f, '__qualname__', repr(f))}"
    blob = pickle.dumps((name, args), protocol=4)
    return hashlib.sha256(blob).hexdigest()[:32]


class TaskStore:
    """The results directory of one checkpointed task list (module doc)."""

    def __init__(self, directory: str | Path) -> None:
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        manifest = self.dir / "manifest.json"
        code = code_fingerprint()
        if manifest.exists():
            try:
                old = json.loads(manifest.read_text()).get("code")
            except (OSError, ValueError):
                old = None
            if old != code:  # results of other code: start afresh
                for p in self.dir.glob("*.pkl"):
                    p.unlink()
        manifest.write_text(json.dumps({"code": code}) + "\n")

    def path(self, key: str) -> Path:
        """The file of task ``key``."""
        return self.dir / f"{key}.pkl"

    def load(self, key: str) -> tuple[bool, Any]:
        """``(True, result)`` if task ``key`` is done, else ``(False, None)`` (also for a file
        that cannot be read back, which is then run again)."""
        p = self.path(key)
        if not p.exists():
            return False, None
        try:
            with p.open("rb") as fh:
                return True, pickle.load(fh)
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError):
            return False, None

    def save(self, key: str, result: Any) -> None:
        """Write task ``key``'s result atomically."""
        fd, tmp = tempfile.mkstemp(dir=self.dir, suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            pickle.dump(result, fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, self.path(key))

    def clear(self) -> None:
        """Remove the directory and everything in it."""
        shutil.rmtree(self.dir, ignore_errors=True)


Runner = Callable[[Sequence[Task], Callable[[int, Any], None]], None]


def run_checkpointed(tasks: Sequence[Task], directory: str | Path, runner: Runner) -> list[Any]:
    """``[f(*args) for f, args in tasks]``, loading done tasks from ``directory`` and saving
    each new result as ``runner(pending, on_result)`` reports it (module doc).

    ``runner`` runs the pending tasks and calls ``on_result(i, result)`` for each as it
    finishes (``i`` indexes ``pending``); it raises on a failed task.
    """
    store = TaskStore(directory)
    keys = [task_key(f, args) for f, args in tasks]
    results: list[Any] = [None] * len(tasks)
    todo: list[int] = []
    for i, key in enumerate(keys):
        done, value = store.load(key)
        if done:
            results[i] = value
        else:
            todo.append(i)
    finished = len(tasks) - len(todo)

    def on_result(j: int, value: Any) -> None:
        nonlocal finished
        i = todo[j]
        store.save(keys[i], value)
        results[i] = value
        finished += 1

    try:
        runner([tasks[i] for i in todo], on_result)
    except Exception as exc:
        detail = " ".join(f"{type(exc).__name__}: {exc}".split())
        if len(detail) > 300:
            detail = detail[:297] + "..."
        raise RunInterrupted(
            f"{len(tasks) - finished} of {len(tasks)} tasks not finished ({finished} saved in "
            f"{store.dir}); a task failed: {detail}; rerun the same command with the same "
            "--out to resume"
        ) from exc
    return results
