"""First use: ``import qpik`` and the first control step of a new process, cold and cached.

numba compiles qpik's kernels on first use and caches them on disk (``cache=True``). A fresh
install has no cache; every later process loads it. This script measures both, each in a new
Python process started by :mod:`subprocess`, with ``NUMBA_CACHE_DIR`` pointed at an empty
temporary folder for the cold runs (what a fresh install sees) and at the folder the cold run
filled for the cached runs:

* ``import_s`` — ``import qpik``;
* ``first_step_s`` — building the README's controller and the first ``QPController.step`` of
  the tasks form (``[[PoseTask], [PostureTask]]`` strict, the README's loop) on the Panda URDF of
  ``example-robot-data`` (tip ``panda_hand``), or the 7-DOF example arm without it, including
  what the first step compiles;
* ``second_step_s`` — the next step (compiled code only).

``python -m experiments.first_step [--repeats R]`` prints the medians over ``R`` cold and ``R``
cached processes (default 3) as JSON. ``--kernels`` runs one cold process instead and prints
what it compiles: each top-level numba compilation (a kernel called from Python, with the
kernels it calls compiled inside it) with its seconds, by phase (``construct``: building the
controller, ``steps``: the two steps), and ``own``: how many functions numba compiled, at any
depth, and the largest of their own times (each compilation's seconds less its callees').
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

CHILD = r"""
import json, time
t0 = time.perf_counter()
import numpy as np
import qpik
from qpik.tasks import PoseTask, PostureTask
t1 = time.perf_counter()
from importlib import metadata
try:
    files = metadata.files("example-robot-data") or []
    rel = "panda_description/urdf/panda.urdf"
    urdf = next(str(f.locate()) for f in files if str(f).endswith(rel))
    robot = qpik.robots.from_urdf(urdf, tip="panda_hand", a_max=10.0)
    arm = "panda"
except (metadata.PackageNotFoundError, StopIteration):
    robot, arm = qpik.robots.example_arm7(), "arm7"
ctrl = qpik.QPController(robot, qpik.ControllerConfig.from_dict({"solver": "daqp", "dt": 1e-3}))
q = np.clip(np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8]), robot.limits.q_min, robot.limits.q_max)
v = np.zeros(robot.n)
target = robot.pose(q)
pose, posture = PoseTask(target, gain=10.0), PostureTask(q, gain=1.0)
t2 = time.perf_counter()
res = ctrl.step(q, v, tasks=[[pose], [posture]])
t3 = time.perf_counter()
target[:3, 3] += 1e-4
pose.set_target(target)
res = ctrl.step(q + res.v * 1e-3, res.v, tasks=[[pose], [posture]])
t4 = time.perf_counter()
print(json.dumps({"arm": arm, "import_s": t1 - t0, "first_step_s": t3 - t1,
                  "second_step_s": t4 - t3, "status": res.status.value}))
"""


PROFILE = r"""
import time
from numba.core import dispatcher

PHASE, DEPTH, LOG, INNER, OWN = ["import"], [0], [], [], {}
_compile = dispatcher.Dispatcher.compile


def compile(self, sig):
    t, before = time.perf_counter(), len(self.overloads)
    DEPTH[0] += 1
    INNER.append(0.0)
    try:
        return _compile(self, sig)
    finally:
        DEPTH[0] -= 1
        inner, took = INNER.pop(), time.perf_counter() - t
        if INNER:
            INNER[-1] += took
        name = f"{self.py_func.__module__}.{self.py_func.__qualname__}"
        if len(self.overloads) > before:  # this compilation's own time, its callees' apart
            OWN[name] = OWN.get(name, 0.0) + took - inner
        if DEPTH[0] == 0 and len(self.overloads) > before:
            LOG.append({"phase": PHASE[0], "kernel": name, "s": took})


dispatcher.Dispatcher.compile = compile
"""


def profile_source() -> str:
    """:data:`CHILD` recording each top-level compilation (``--kernels``)."""
    src = CHILD.replace("ctrl = qpik.", "PHASE[0] = 'construct'\nctrl = qpik.", 1)
    src = src.replace("res = ctrl.step(", "PHASE[0] = 'steps'\nres = ctrl.step(", 1)
    return PROFILE + src + "print(json.dumps({'log': LOG, 'own': OWN}))\n"


def run_child(cache_dir: str, code: str = CHILD) -> Any:
    """One new process with ``NUMBA_CACHE_DIR = cache_dir``: its timings (module doc)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True,
        check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def median(rows: list[dict], key: str) -> float:
    return float(np.median([r[key] for r in rows]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="processes of each kind (3)")
    parser.add_argument("--kernels", action="store_true", help="what one cold process compiles")
    args = parser.parse_args(argv)
    if args.kernels:
        with tempfile.TemporaryDirectory() as cache:
            got = run_child(cache, profile_source())
        log, own = got["log"], got["own"]
        phases = {p: [r for r in log if r["phase"] == p] for p in ("construct", "steps")}
        summary: dict[str, Any] = {
            p: {
                "seconds": round(sum(r["s"] for r in rows), 2),
                "kernels": {r["kernel"]: round(r["s"], 2) for r in rows},
            }
            for p, rows in phases.items()
        }
        ranked = sorted(own.items(), key=lambda kv: -kv[1])
        summary["own"] = {
            "compiled": len(own),
            "seconds": round(sum(own.values()), 2),
            "largest": {k: round(v, 2) for k, v in ranked[:15]},
        }
        print(json.dumps(summary, indent=2))
        return 0
    cold, cached = [], []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as cache:
            cold.append(run_child(cache))
            cached.append(run_child(cache))
    keys = ("import_s", "first_step_s", "second_step_s")
    summary = {
        "arm": cold[0]["arm"],
        "cold": {k: median(cold, k) for k in keys},
        "cached": {k: median(cached, k) for k in keys},
        "repeats": args.repeats,
    }
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
